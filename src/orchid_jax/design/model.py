"""``DesignableModel``: an MJCF text and its design primitives, as a traced model and as MJCF."""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from orchid_jax.design.export import edit_spec, precise_xml
from orchid_jax.design.plan import make_plans
from orchid_jax.design.primitives import Primitive
from orchid_jax.design.setconst import set_const, subtree_mass
from orchid_jax.design.space import DesignSpace
from orchid_jax.design.traced import design_fields

__all__ = ["DesignableModel"]


class DesignableModel:
    """An MJCF model whose named primitives are a traced design vector.

    Args:
      xml: MJCF text (assets referenced by relative paths are not supported).
      params: the design primitives (:class:`Mass`, :class:`Length`, :class:`Radius`,
        :class:`Gear`, :class:`Mount`), in the order of v.
      margin_fraction: width of each soft bounding zone as a fraction of the range.

    Raises:
      ValueError: one message naming the primitive and the MJCF element, for a missing
        body or actuator, bounds that do not contain the MJCF's value, or a geometry the
        primitive cannot change exactly (see :mod:`orchid_jax.design.plan`).

    Example:
      >>> dm = DesignableModel(xml, (Mass("m", "cart", 0.5, 2.0),))
      >>> sys = jax.jit(dm.system)(jnp.array([1.5]))   # an mjx.Model with a 1.5 kg cart
    """

    def __init__(self, xml: str, params: Sequence[Primitive], margin_fraction: float = 0.05):
        # Keep the user's text as the source: a round trip through MjSpec.to_xml would round
        # every number in the model to 6 significant digits (1/0.035 = 28.571428571428573
        # became 28.5714, a rod inertia 1/12 became 0.0833333).
        self._xml = xml
        try:
            spec = mujoco.MjSpec.from_string(self._xml)
            self.mj_model = spec.compile()
        except ValueError as e:
            raise ValueError(f"MuJoCo could not compile the MJCF: {e}") from None
        self.params = tuple(params)
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise ValueError(f"design parameter names must be unique; got {names}")
        self._plans, self._gears, self._mounts, default = make_plans(spec, self.mj_model,
                                                                     self.params)
        lower = np.array([p.lower for p in self.params], float)
        upper = np.array([p.upper for p in self.params], float)
        for p, d in zip(self.params, default):
            if not p.lower < d < p.upper:
                raise ValueError(f"design parameter {p.name}: the MJCF's value {d:g} {p.unit} "
                                 f"must lie strictly inside its bounds [{p.lower:g}, "
                                 f"{p.upper:g}]; widen the bounds or edit the MJCF")
        self.space = DesignSpace(tuple(names), tuple(p.unit for p in self.params), default,
                                 lower, upper,
                                 tuple(p.reason for p in self.params), margin_fraction)
        self._mx = {}

    def base_model(self) -> mjx.Model:
        """The default model on device, in the current default float dtype."""
        key = bool(jax.config.jax_enable_x64)
        if key not in self._mx:
            with jax.ensure_compile_time_eval():  # first call may be inside a trace
                self._mx[key] = mjx.put_model(self.mj_model, device=jax.local_devices()[0])
        return self._mx[key]

    def system(self, v, constants: bool = True) -> mjx.Model:
        """The MJX model of design v.

        Only the designable primitives are set from v; every dependent field (inertia,
        frames, child positions, subtree masses and the ``mj_setConst`` constants
        ``dof_invweight0``, ``body_invweight0``, ``tendon_invweight0``, ``dof_M0``,
        ``actuator_acc0``) is recomputed.

        Args:
          v: design vector, shape (n,), in the units of ``space.units``. Not checked (it may
            be a tracer); call ``space.check`` on concrete values.
          constants: recompute the ``mj_setConst`` constants. False leaves them at the
            compiled model's values (the subtree masses are still recomputed): only for a
            stepper that never reads them (the lean step of ``orchid_jax.physics.tree_step``),
            where it saves tracing and compiling a kinematics and mass-matrix pass per
            design.

        Returns:
          An ``mjx.Model`` whose design-dependent fields and constants follow v.
        """
        base = self.base_model()
        dtype = base.body_mass.dtype
        v = jnp.asarray(v, dtype)
        fields = design_fields(self._plans, self._gears, self._mounts, base, v, dtype)
        sys = base.replace(**fields)
        if constants:
            return set_const(sys, self.mj_model)
        return sys.replace(body_subtreemass=subtree_mass(sys, self.mj_model))

    def to_spec(self, v) -> mujoco.MjSpec:
        """A ``mujoco.MjSpec`` of design v (v is checked first)."""
        v = self.space.check(v)
        spec = mujoco.MjSpec.from_string(self._xml)
        spec.compile()  # gives each element its id in the model
        return edit_spec(spec, self.mj_model, self._plans, self._gears, self._mounts, v)

    def to_mjcf(self, v) -> str:
        """MJCF text of design v, compilable by ``mujoco.MjModel.from_xml_string``.

        The user's MJCF text with the designed attributes rewritten at full double precision,
        so the text compiles to the same model as :meth:`to_spec`. (``MjSpec.to_xml`` prints
        6 significant digits; it is used only for layouts this rewrite does not handle, such
        as ``<frame>``, and then only the designed values are exact.)

        Args:
          v: design vector (checked: raises ValueError when out of bounds or malformed).
        """
        spec = self.to_spec(v)
        compiled = spec.compile()
        for xml in (self._xml, spec.to_xml()):
            text = precise_xml(xml, compiled, spec, self._plans, self._gears, self._mounts)
            if text is not None:
                return text
        return spec.to_xml()
