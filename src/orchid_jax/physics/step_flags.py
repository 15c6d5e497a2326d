"""MuJoCo disable flags that cannot change a model's step, derived from the model itself.

Setting such a flag skips work whose result is known to be zero for the model (and for
every design of it, since no design primitive touches damping, stiffness or fluid
parameters), so the step is cheaper and its result the same:

- ``EULERDAMP``: the Euler integrator refactorises ``M + h D`` and solves again for the
  implicit joint damping ``D``; with no damping on any DOF that solve returns the
  acceleration the forward pass already has (MuJoCo's C integrator skips it in that case).
- ``SPRING | DAMPER``: passive forces are zero without joint or tendon stiffness and
  damping, gravity compensation and fluid forces.

Sensors, constraints and contacts need no flag: MJX already skips them when the model has
none (their sizes are static).
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import mjx

__all__ = ["exact_disable_flags", "with_flags"]


def exact_disable_flags(m: mujoco.MjModel) -> int:
    """Disable bits that leave ``mjx.step`` of ``m`` unchanged (see the module docstring).

    Args:
      m: the compiled MuJoCo model.

    Returns:
      an ``int`` of ``mujoco.mjtDisableBit`` values, 0 when none applies.
    """
    flags = 0
    no_damping = not np.any(m.dof_damping) and not np.any(m.tendon_damping)
    no_stiffness = not np.any(m.jnt_stiffness) and not np.any(m.tendon_stiffness)
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER and not np.any(m.dof_damping):
        flags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    no_gravcomp = not np.any(m.body_gravcomp)
    no_fluid = m.opt.density == 0 and m.opt.viscosity == 0
    if no_damping and no_stiffness and no_gravcomp and no_fluid:
        flags |= int(mujoco.mjtDisableBit.mjDSBL_SPRING | mujoco.mjtDisableBit.mjDSBL_DAMPER)
    return flags


def with_flags(sys: mjx.Model, flags: int) -> mjx.Model:
    """``sys`` with the disable bits ``flags`` added (static: no array changes)."""
    if not flags:
        return sys
    opt = sys.opt
    return sys.replace(opt=opt.replace(disableflags=type(opt.disableflags)(
        int(opt.disableflags) | flags)))
