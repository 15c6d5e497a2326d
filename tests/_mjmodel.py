"""The fields of a compiled MuJoCo model, for oracle tests that compare two models."""

from __future__ import annotations

import mujoco
import numpy as np


def model_fields(m: mujoco.MjModel, kinds: str = "fiu") -> dict[str, np.ndarray]:
    """Every array of ``m`` and every number of ``m``, ``m.opt`` and ``m.stat`` whose dtype
    kind is in ``kinds`` ("f" float, "i" int, "u" unsigned), by name (``opt.``/``stat.``
    prefixed)."""
    out = {}
    for obj, prefix in ((m, ""), (m.opt, "opt."), (m.stat, "stat.")):
        for k in dir(obj):
            if k.startswith("_"):
                continue
            try:
                x = getattr(obj, k)
            except Exception:  # noqa: BLE001 (some properties raise on empty models)
                continue
            if isinstance(x, (int, float, np.number)) and not isinstance(x, bool):
                x = np.asarray(x)
            if isinstance(x, np.ndarray) and x.dtype.kind in kinds:
                out[prefix + k] = x
    return out
