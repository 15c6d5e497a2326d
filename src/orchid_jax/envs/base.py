"""The environment contract shared by the four systems.

An :class:`Env` is static data (its MJCF, design primitives, episode length) plus four small
functions that each system defines: ``_init_q`` (initial state), ``_obs``, ``_reward`` and
``_terminated``. Everything traced is an argument: the model ``sys = env.system(v)`` is passed
into every ``reset`` and ``step``, so ``jax.grad`` and ``jax.vmap`` reach the design through it.
"""

from __future__ import annotations

import functools
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from orchid_jax import _assets
from orchid_jax.errors import SettingError
from orchid_jax.design import DesignableModel, DesignSpace, Primitive
from orchid_jax.physics import constraint_step
from orchid_jax.physics.step_flags import exact_disable_flags, with_flags

__all__ = ["Env", "State"]


@struct.dataclass
class State:
    """One environment state.

    Attributes:
      data: the ``mjx.Data`` after the last step.
      obs: observation, shape (observation_size,).
      reward: reward of the last step (scalar).
      terminated: the episode ended in a terminal state (no bootstrapping).
      truncated: the episode hit its time limit (bootstrap from the critic).
      info: per-system extras; always has ``"t"`` (steps taken, int32) and
        ``"prev_obs"`` (the observation before the last step).
    """

    data: mjx.Data
    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    info: dict[str, Any] = struct.field(default_factory=dict)

    @property
    def done(self) -> jax.Array:
        return jnp.logical_or(self.terminated, self.truncated)


#: the hooks every system defines, with their signatures for the error that names them
_REQUIRED = {"_init_q": "_init_q(key, sys) -> (qpos, qvel)",
             "_obs": "_obs(data) -> observation",
             "_reward": "_reward(prev_obs, obs, action, terminated) -> reward"}


class Env:
    """A co-designable MJX environment.

    Subclasses set ``name``, ``xml_file`` (or override :meth:`mjcf`), ``design_params``,
    ``episode_length`` and implement ``_init_q``, ``_obs``, ``_reward`` and ``_terminated``.
    What a system says about itself for training lives here too, once: the controllers it
    supports (PID when it sets ``pid_obs_index``) and ``solved_threshold``; the tuned
    training settings of orchid_jax's systems live apart, in :mod:`orchid_jax.learn.tuned`
    (a user's system may set ``train_defaults``). A user's own system is a subclass in
    their own module, run with
    ``python -m orchid_jax.train --env my_module:MyRobot`` or registered with
    :func:`orchid_jax.register`.

    The least a subclass defines is its MJCF (``xml_file`` or :meth:`mjcf`), one design
    primitive and ``_init_q``, ``_obs`` and ``_reward``; every other attribute has a default
    (no observation scaling, no termination, 1000-step episodes, the MLP controller only
    until ``pid_obs_index`` and ``pid_reference`` are set). A definition that leaves out
    something without a default is refused with one error naming it.
    """

    name: str = ""
    #: MJCF file in orchid_jax's asset directory (a user system overrides :meth:`mjcf`).
    xml_file: str = ""
    design_params: Sequence[Primitive] = ()
    episode_length: int = 1000
    #: per-system reference for the PID controller: which observation entries form the error
    #: of each action, and the reference values they are driven to.
    pid_obs_index: Sequence[int] = ()
    pid_reference: Sequence[float] = ()
    #: episode return that counts as solved, with the reason (see each module docstring).
    solved_threshold: float = 0.0
    #: per-entry scale that brings observations to O(1) for the networks (unset: all ones).
    obs_scale: Sequence[float] = ()
    #: the controllers the system supports ("pid" needs ``pid_error``: ``pid_obs_index`` and
    #: ``pid_reference``, or an override).
    controllers: tuple[str, ...] = ("mlp", "pid")
    #: why the system has no PID controller, when ``controllers`` leaves it out.
    no_pid_reason: str = ""
    #: the units of the design optimizer's steps (``TrainConfig.design_units``): "range",
    #: a fraction of each parameter's bounds, moves parameters of every unit alike.
    design_units: str = "range"
    #: a user system's tuned :class:`orchid_jax.train.TrainConfig` fields, an
    #: :class:`orchid_jax.learn.tuned.Tuned` or ``{"common": {...}, "mlp": {...}, "pid":
    #: {...}}`` (controller entries override common ones); empty: orchid_jax's own for
    #: ``name`` (``orchid_jax/learn/tuned/<name>.py``), else TrainConfig's defaults.
    train_defaults: Any = {}
    #: how :meth:`step` advances the physics: "auto" takes the lean step
    #: (``physics/constraint_step.py``) for a model without constraint rows that it can step
    #: (``constraint_step.unsupported``) and whose observation reads only what it computes,
    #: and ``mjx.step`` otherwise; "lean" the lean step, joint limits and contacts included,
    #: or an error; "mjx" always ``mjx.step``. Models with limits or contacts take the lean
    #: step only when asked: one physics step per control step, without the checkpointed
    #: frame-skip loop of the legged envs (which set "lean"), its differentiated window
    #: compiles longer than ``mjx.step``'s (docs/design.md, "The lean step with limits and
    #: contacts").
    physics: str = "auto"

    @classmethod
    def check_controller(cls, controller: str) -> None:
        """Raise ValueError (saying what to use instead) when ``controller`` is unsupported."""
        if (controller == "pid" and "pid" in cls.controllers and not cls.pid_obs_index
                and cls.pid_error is Env.pid_error):
            raise SettingError("{system} has no PID controller: it sets no pid_obs_index and "
                               "pid_reference (which observation entries the PID drives to "
                               "which set points); set both, or use {controller} mlp",
                               system=cls.name or cls.__name__)
        if controller not in cls.controllers:
            why = f" ({cls.no_pid_reason})" if controller == "pid" and cls.no_pid_reason else ""
            raise SettingError("{system} has no {kind} controller{why}; use {controller} "
                               "{choices}", system=cls.name or cls.__name__,
                               kind=controller.upper(), why=why,
                               choices=" or ".join(cls.controllers))

    def mjcf(self) -> str:
        """The system's MJCF text (default: ``xml_file`` from orchid_jax's assets)."""
        return _assets.read_mjcf(self.xml_file)

    def __init__(self):
        self._check_definition()
        self.model = DesignableModel(self.mjcf(), self.design_params)
        self.design_space: DesignSpace = self.model.space
        self.action_size: int = self.model.mj_model.nu
        self.dt: float = float(self.model.mj_model.opt.timestep)
        self.observation_size: int = int(
            jax.eval_shape(self._obs, self._dummy_data()).shape[-1])
        self.obs_scale = self._checked_obs_scale()

    def _check_definition(self) -> None:
        """Raise ValueError naming what a subclass left out that has no default."""
        cls, who = type(self), self.name or type(self).__name__
        if not self.xml_file and cls.mjcf is Env.mjcf:
            raise ValueError(f"{who}: set xml_file (an MJCF file in orchid_jax's assets) or "
                             f"override mjcf() to return the MJCF text")
        required = [f for f in _REQUIRED if f != "_reward" or cls._outcome is Env._outcome]
        missing = [f for f in required if getattr(cls, f) is getattr(Env, f)]
        if missing:
            raise ValueError(f"{who} must define {', '.join(_REQUIRED[f] for f in missing)}")
        if not self.design_params:
            raise ValueError(f"{who}: design_params is empty; name at least one designable "
                             f"primitive (Mass, Length, Radius, Gear or Mount)")
        if len(self.pid_obs_index) != len(self.pid_reference):
            raise ValueError(f"{who}: pid_obs_index and pid_reference must have the same "
                             f"length, got {len(self.pid_obs_index)} and "
                             f"{len(self.pid_reference)}")

    def _checked_obs_scale(self) -> tuple[float, ...]:
        """``obs_scale`` as a tuple, all ones where the system leaves it unset."""
        if not len(self.obs_scale):
            return (1.0,) * self.observation_size
        if len(self.obs_scale) != self.observation_size:
            raise ValueError(f"{self.name or type(self).__name__}: obs_scale has "
                             f"{len(self.obs_scale)} entries but _obs returns "
                             f"{self.observation_size}; give one scale per observation entry "
                             f"or leave obs_scale unset (no scaling)")
        return tuple(float(x) for x in self.obs_scale)

    def __repr__(self):
        return f"orchid_jax.make({self.name!r})"

    @functools.cached_property
    def step_flags(self) -> int:
        """MuJoCo disable bits that cannot change this model's step, added by :meth:`step`
        (``physics/step_flags.py``); assign 0 to step the model exactly as compiled."""
        return exact_disable_flags(self.model.mj_model)

    @functools.cached_property
    def lean_tree(self) -> "constraint_step.Plan | None":
        """The model's structure for the lean step, or None when :meth:`step` uses
        ``mjx.step`` (see ``physics``; ``lean_reason`` says why)."""
        if self.physics not in ("auto", "mjx", "lean"):
            raise ValueError(f"{self.name}: physics must be 'auto', 'mjx' or 'lean', "
                             f"got {self.physics!r}")
        if self.physics == "mjx":
            return None
        why = constraint_step.unsupported(self.model.mj_model) or self._stale_reads()
        if why and self.physics == "lean":
            raise ValueError(f"{self.name}: the lean step cannot step this model ({why}); "
                             f"use physics='auto' or 'mjx'")
        if why:
            return None
        plan = constraint_step.Plan.of(self.model.mj_model)
        return None if plan.has_rows and self.physics == "auto" else plan

    @property
    def lean_reason(self) -> str | None:
        """Why :meth:`step` uses ``mjx.step`` (None when it takes the lean step)."""
        if self.physics == "mjx":
            return "physics is 'mjx'"
        return None if self.lean_tree is not None else (
            constraint_step.unsupported(self.model.mj_model) or self._stale_reads()
            or "it has joint limits or contacts, which take the lean step only with "
               "physics='lean'")

    def _stale_reads(self) -> str | None:
        """Which derived fields the observation reads that the lean step leaves stale."""
        data = self._dummy_data()
        names = [n for n in constraint_step.stale_fields(data) if np.size(getattr(data, n))]
        fields = {n: getattr(data, n) for n in names}
        jaxpr = jax.make_jaxpr(lambda f: self._obs(data.replace(**f)))(fields).jaxpr
        used = {id(v) for e in jaxpr.eqns for v in e.invars} | {id(v) for v in jaxpr.outvars}
        read = [n for n, v in zip(sorted(fields), jaxpr.invars) if id(v) in used]
        if not read:
            return None
        return (f"its observation reads {', '.join(read)}, which the lean step does not "
                "compute (it advances qpos, qvel, qacc, qacc_warmstart, qfrc_constraint)")

    # Env objects are static configuration: hash by identity so they can be jit-static.
    __hash__ = object.__hash__

    def _dummy_data(self):
        return mjx.make_data(self.model.mj_model, device=jax.local_devices()[0])

    # -- public API -----------------------------------------------------------------------

    def system(self, v) -> mjx.Model:
        """The MJX model of design v (SI units); differentiable, jittable, vmappable in v."""
        return self.model.system(v)

    def step_system(self, v) -> mjx.Model:
        """The model of design v that :meth:`reset` and :meth:`step` need: :meth:`system`,
        less the ``mj_setConst`` constants when the lean step advances the physics (it
        never reads them; see ``DesignableModel.system``). The trainer's windows use it; a
        system that overrides :meth:`system` overrides this too."""
        plan = self.lean_tree
        return self.model.system(v, constants=plan is None or plan.has_rows)

    def to_mjcf(self, v) -> str:
        """MJCF text of design v (checked first), ready for MuJoCo and for the workshop."""
        return self.model.to_mjcf(v)

    def reset(self, sys: mjx.Model, key: jax.Array, forward: bool = True) -> State:
        """Start an episode.

        Args:
          sys: ``env.system(v)``.
          key: PRNG key for the initial state.
          forward: run ``mjx.forward`` so that every derived field of ``state.data`` is
            set. The trainer passes False: ``step`` recomputes them from qpos and qvel, and
            the observations read only those, so a second compiled forward pass is saved.
        """
        qpos, qvel = self._init_q(key, sys)
        data = self._initial_data(sys, qpos, qvel, forward)
        obs = self._obs(data)
        zero = jnp.zeros((), data.qpos.dtype)
        false = jnp.zeros((), bool)
        return State(data=data, obs=obs, reward=zero, terminated=false, truncated=false,
                     info={"t": jnp.zeros((), jnp.int32), "prev_obs": obs})

    def step(self, sys: mjx.Model, state: State, action: jax.Array) -> State:
        """Advance one control step.

        Args:
          sys: ``env.system(v)``.
          state: the current state.
          action: shape (action_size,), in [-1, 1] (values outside are clipped by the
            actuators' control range).

        Raises:
          ValueError: when the action has the wrong shape.
        """
        action = jnp.asarray(action)
        if action.shape != (self.action_size,):
            raise ValueError(f"{self.name}: action must have shape ({self.action_size},), "
                             f"got {action.shape}")
        data = self._advance(sys, state.data, action)
        obs, reward, terminated = self._outcome(state, data, action)
        t = state.info["t"] + 1
        truncated = jnp.logical_and(t >= self.episode_length, jnp.logical_not(terminated))
        info = dict(state.info, t=t, prev_obs=state.obs)
        return State(data=data, obs=obs, reward=reward, terminated=terminated,
                     truncated=truncated, info=info)

    # -- the physics (a system not stepped by MJX overrides these two) ------------------

    def _initial_data(self, sys, qpos, qvel, forward: bool):
        """The data of a fresh episode at ``(qpos, qvel)`` (see :meth:`reset`)."""
        # this process's device: MJX's default, jax.devices()[0], is process 0's
        data = mjx.make_data(sys, device=jax.local_devices()[0])
        data = data.replace(qpos=qpos.astype(data.qpos.dtype), qvel=qvel.astype(data.qvel.dtype))
        return mjx.forward(sys, data) if forward else data

    def _advance(self, sys, data, action):
        """The data one control step after ``data`` under ``action`` (see :meth:`step`)."""
        data = data.replace(ctrl=action.astype(data.ctrl.dtype))
        data = self._apply_forces(sys, data)
        flagged, tree = with_flags(sys, self.step_flags), self.lean_tree
        data = mjx.step(flagged, data) if tree is None else \
            constraint_step.step(tree, flagged, data)
        return self._post_step(sys, data)

    # -- per-system hooks ----------------------------------------------------------------

    def _outcome(self, prev: State, data, action):
        """(observation, reward, terminated) of the step from ``prev`` to ``data``: from
        ``_obs``, ``_terminated`` and ``_reward``. A system whose reward or termination reads
        the physics state, not only the observations, overrides this instead."""
        obs = self._obs(data)
        terminated = self._terminated(obs)
        reward = self._reward(prev.obs, obs, action, terminated).astype(obs.dtype)
        return obs, reward, terminated

    def _init_q(self, key, sys):
        raise NotImplementedError

    def _obs(self, data) -> jax.Array:
        raise NotImplementedError

    def _reward(self, prev_obs, obs, action, terminated) -> jax.Array:
        raise NotImplementedError

    def _terminated(self, obs) -> jax.Array:
        return jnp.zeros((), bool)

    def _apply_forces(self, sys, data):
        return data

    def _post_step(self, sys, data):
        return data

    # -- helpers for controllers ---------------------------------------------------------

    def pid_error(self, obs: jax.Array) -> jax.Array:
        """Error signal e_t of the PID controller (eq. 5): reference minus measurement.

        Returns:
          shape (action_size,).
        """
        if not self.pid_obs_index:
            raise ValueError(f"{self.name} has no PID reference (the paper uses no PID here)")
        idx = np.asarray(self.pid_obs_index)
        return jnp.asarray(self.pid_reference, obs.dtype) - obs[..., idx]
