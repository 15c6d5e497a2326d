"""The design space: names, units, bounds of a design vector, and its smooth bounding.

``DesignSpace.bound`` maps an unconstrained optimiser variable w onto [lower, upper] (the
paper's eq. (11) made continuous); ``unbound`` inverts it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["DesignSpace", "soft_bound", "soft_unbound"]


@jax.custom_jvp
def _expm1(x):
    """expm1 whose derivative is exp(x): jnp.expm1's is expm1(x) + 1, which rounds to exactly
    0 once expm1(x) rounds to -1 (x < -17 in float32, x < -37 in float64), a flat spot."""
    return jnp.expm1(x)


@_expm1.defjvp
def _expm1_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    return jnp.expm1(x), jnp.exp(x) * t


def _celu(z, alpha):
    return jnp.where(z >= 0, z, alpha * _expm1(jnp.minimum(z, 0.0) / alpha))


def _celu_inv(y, alpha):
    # y below -alpha (out of celu's range by rounding, at a bound) maps to -inf, not NaN
    return jnp.where(y >= 0, y, alpha * jnp.log1p(jnp.maximum(jnp.minimum(y, 0.0) / alpha, -1.0)))


def soft_bound(w, lower, upper, margin):
    """Smooth map from R onto the open interval (lower, upper).

    The paper's eq. (11) made continuous: a CELU-shaped soft floor followed by a CELU-shaped
    soft ceiling,

        f(w) = lower + m + celu(w - lower - m; m),  v = upper - m - celu(upper - m - f(w); m),

    with ``celu(z; m) = z`` for z >= 0 and ``m (exp(z/m) - 1)`` below. It is the identity on
    [lower + m, upper - m], C1 everywhere, strictly increasing, and never leaves the bounds
    in exact arithmetic (in floating point it can round one ulp past them far out in a soft
    zone; :meth:`DesignSpace.bound` clamps that).

    Args:
      w: unconstrained value(s), same units as the bounds.
      lower: lower bound(s).
      upper: upper bound(s).
      margin: width m of each soft zone (same units).

    Returns:
      The bounded value(s).
    """
    f = lower + margin + _celu(w - lower - margin, margin)
    return upper - margin - _celu(upper - margin - f, margin)


def soft_unbound(v, lower, upper, margin):
    """Inverse of :func:`soft_bound` for v strictly inside (lower, upper)."""
    f = upper - margin - _celu_inv(upper - margin - v, margin)
    return lower + margin + _celu_inv(f - lower - margin, margin)


@dataclasses.dataclass(frozen=True, eq=False)
class DesignSpace:
    """Names, units, defaults and bounds of a design vector, and its smooth bounding.

    Attributes:
      names: parameter names.
      units: SI unit of each parameter.
      default: default design (the MJCF's values).
      lower: lower bounds.
      upper: upper bounds.
      reasons: why each bound is where it is.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    default: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    reasons: tuple[str, ...] = ()
    margin_fraction: float = 0.05

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def margin(self) -> np.ndarray:
        return self.margin_fraction * (self.upper - self.lower)

    def bound(self, w):
        """Unconstrained raw design w -> v in [lower, upper]; identity well inside.

        Deep in a soft zone the smooth value rounds onto (or one ulp past) a bound, and a
        bound need not be representable in w's dtype (0.6 in float32 is 0.6000000238). The
        value is therefore clamped to the bounds rounded inward to w's dtype, so that
        :meth:`check` accepts every output; the clamp passes the smooth map's gradient
        straight through, so the gradient stays positive wherever it is representable.
        """
        w = jnp.asarray(w)
        v = soft_bound(w, self._arr(self.lower, w), self._arr(self.upper, w),
                       self._arr(self.margin, w))
        lo, hi = self._inward_bounds(v.dtype)
        return v + jax.lax.stop_gradient(jnp.clip(v, lo, hi) - v)

    def _inward_bounds(self, dtype):
        """[lower, upper] as values of ``dtype`` that lie inside the float64 bounds."""
        lo = np.asarray(self.lower, np.float64).astype(dtype)
        hi = np.asarray(self.upper, np.float64).astype(dtype)
        up, down = np.asarray(np.inf, dtype), np.asarray(-np.inf, dtype)
        lo = np.where(lo.astype(np.float64) < self.lower, np.nextafter(lo, up), lo)
        hi = np.where(hi.astype(np.float64) > self.upper, np.nextafter(hi, down), hi)
        return lo.astype(dtype), hi.astype(dtype)

    def unbound(self, v):
        """Inverse of :meth:`bound`, for v in [lower, upper].

        At a bound the exact inverse is infinite (the soft zone reaches the bound only at
        infinity). There, and within rounding of a bound, ``w`` is the finite value past
        which :meth:`bound` no longer moves in v's dtype: ``lower + m log(eps)`` (``upper -
        m log(eps)``), where the soft zone's slope is ``eps / e``. A design started at a
        bound therefore stays there; everywhere else this is the exact inverse.
        """
        v = jnp.asarray(v)
        lower, upper, m = (self._arr(x, v) for x in (self.lower, self.upper, self.margin))
        w = soft_unbound(jnp.clip(v, lower, upper), lower, upper, m)
        reach = -m * np.log(np.finfo(w.dtype).eps)
        return jnp.clip(w, lower - reach, upper + reach)

    @staticmethod
    def _arr(x, like):
        dtype = like.dtype if jnp.issubdtype(like.dtype, jnp.floating) else jnp.result_type(float)
        return jnp.asarray(x, dtype)

    def check(self, v) -> np.ndarray:
        """Eagerly validate a design; return it as a float numpy array.

        Raises:
          ValueError: naming the parameter and its bounds when v has the wrong length, is
            not finite, or lies outside [lower, upper].
        """
        params = ", ".join(f"{n} in [{lo:g}, {hi:g}] {u}" for n, lo, hi, u in
                           zip(self.names, self.lower, self.upper, self.units))
        try:
            arr = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(f"design must be a vector of {self.size} numbers "
                             f"({params}); got {v!r}") from e
        if arr.shape != (self.size,):
            raise ValueError(f"design must have shape ({self.size},) for parameters "
                             f"({params}); got shape {arr.shape}")
        for i, name in enumerate(self.names):
            x, lo, hi, u = arr[i], self.lower[i], self.upper[i], self.units[i]
            if not np.isfinite(x):
                raise ValueError(f"design parameter {name} is {x}; it must be a finite "
                                 f"value in [{lo:g}, {hi:g}] {u}")
            if x < lo or x > hi:
                raise ValueError(f"design parameter {name} = {x:g} {u} is outside its "
                                 f"bounds [{lo:g}, {hi:g}] {u}")
        return arr

    def as_dict(self, v) -> dict[str, float]:
        """{name: value} of a design (floats)."""
        return {n: float(x) for n, x in zip(self.names, np.asarray(v))}

    def describe(self) -> str:
        rows = [f"{n} [{u}]: default {d:g}, bounds [{lo:g}, {hi:g}]"
                for n, u, d, lo, hi in zip(self.names, self.units, self.default,
                                           self.lower, self.upper)]
        return "\n".join(rows)
