"""The types of tuned settings: which TrainConfig fields a system sets, and why."""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

__all__ = ["Settings", "Tuned"]


@dataclasses.dataclass(frozen=True)
class Settings:
    """:class:`orchid_jax.train.TrainConfig` fields a system tunes; None keeps TrainConfig's
    default. The fields and their meaning are TrainConfig's."""

    num_envs: Optional[int] = None
    window: Optional[int] = None
    total_steps: Optional[int] = None
    estimator: Optional[str] = None
    gamma: Optional[float] = None
    entropy_coef: Optional[float] = None
    value_coef: Optional[float] = None
    lr_actor: Optional[float] = None
    lr_critic: Optional[float] = None
    lr_design: Optional[float] = None
    lr_schedule: Optional[str] = None
    design_units: Optional[str] = None
    clip_actor: Optional[float] = None
    clip_critic: Optional[float] = None
    clip_design: Optional[float] = None
    critic_conditioning: Optional[bool] = None
    normalize_advantages: Optional[bool] = None
    obs_norm: Optional[bool] = None
    score_through_states: Optional[bool] = None
    design_skip_nonfinite: Optional[int] = None
    design_noise: Optional[float] = None
    backward_softening: Optional[float] = None
    eval_episodes: Optional[int] = None
    snapshots: Optional[int] = None
    snapshot_episodes: Optional[int] = None
    init_log_std: Optional[float] = None
    pid_init_gains: Optional[tuple[float, float, float]] = None

    def fields(self) -> dict[str, Any]:
        """The fields that are set."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}


@dataclasses.dataclass(frozen=True)
class Tuned:
    """A system's tuned training settings.

    Attributes:
      system: the ``Env.name`` they are for.
      common: settings of every controller.
      mlp: settings of the MLP controller (over ``common``).
      pid: settings of the PID controller (over ``common``).
      evidence: the results files whose measurements chose them.
    """

    system: str
    common: Settings
    mlp: Settings = Settings()
    pid: Settings = Settings()
    evidence: tuple[str, ...] = ()

    def for_controller(self, controller: str) -> dict[str, Any]:
        """The TrainConfig fields for ``controller`` (a fresh dict).

        Args:
          controller: "mlp" or "pid".
        """
        out = self.common.fields()
        out.update(getattr(self, controller, Settings()).fields())
        return out
