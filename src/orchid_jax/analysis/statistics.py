"""Statistics of the design-gradient check: cosines, norm ratios, bootstrap intervals.

The estimate and the truth of each episode are resampled together (percentile bootstrap
over episodes), so both sampling errors are in the intervals.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["window_statistics", "STABLE_RELATIVE", "STABLE_SIGMAS"]

#: The truth is unstable when another step size differs from the reference by more than this
#: fraction of the reference's norm and by more than STABLE_SIGMAS standard errors.
STABLE_RELATIVE = 0.1
STABLE_SIGMAS = 3.0


def _cos(a, b):
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sum(a * b, axis=-1) / (na * nb)


def _bootstrap_means(x, idx_chunks):
    return np.concatenate([x[idx].mean(axis=1) for idx in idx_chunks])


def window_statistics(K, fd, grads, returns, steps, ref, fractions, bootstrap, confidence, seed):
    n, s, d = fd.shape
    rng = np.random.default_rng(seed)
    chunk = max(1, 4_000_000 // max(n, 1))
    idx_chunks = [rng.integers(0, n, (min(chunk, bootstrap - i), n))
                  for i in range(0, bootstrap, chunk)]
    lo_q, hi_q = 100 * (1 - confidence) / 2, 100 * (1 + confidence) / 2

    def mean_se(x):
        ok = np.all(np.isfinite(x), axis=-1)
        xf = x[ok]
        return xf.mean(axis=0), xf.std(axis=0, ddof=1) / math.sqrt(max(len(xf), 1)), int((~ok).sum())

    truth_all = [mean_se(fd[:, i]) for i in range(s)]
    truth, truth_se, bad_truth = truth_all[ref]
    tnorm = float(np.linalg.norm(truth))
    rel_diff, stable = [], True
    for i in range(s):
        if i == ref:
            rel_diff.append(0.0)
            continue
        diff = fd[:, i] - fd[:, ref]
        m, se, _ = mean_se(diff)
        rel = float(np.linalg.norm(m) / tnorm) if tnorm > 0 else float("inf")
        rel_diff.append(rel)
        if rel > STABLE_RELATIVE and np.any(np.abs(m) > STABLE_SIGMAS * se):
            stable = False
    fd_ref = np.where(np.isfinite(fd[:, ref]), fd[:, ref], 0.0)
    t_boot = _bootstrap_means(fd_ref, idx_chunks)
    out = {}
    for e, g in grads.items():
        m, se, bad = mean_se(g)
        g0 = np.where(np.isfinite(g), g, 0.0)
        b = _bootstrap_means(g0, idx_chunks)
        cb = _cos(b, t_boot)
        with np.errstate(invalid="ignore", divide="ignore"):
            rb = np.linalg.norm(b, axis=-1) / np.linalg.norm(t_boot, axis=-1)
        dm, dse, _ = mean_se(g - fd[:, ref])   # paired: the same episodes
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.abs(dm) / dse
        out[e] = dict(
            gradient=m, gradient_se=se, nonfinite_episodes=bad,
            # Largest |mean(estimate - truth)| / its standard error over the parameters:
            # below ~3 the estimator agrees with the truth within the sampling error.
            max_abs_z=float(np.nanmax(z)) if np.isfinite(z).any() else None,
            cosine=float(_cos(m, truth)) if tnorm > 0 else None,
            cosine_interval=[float(np.nanpercentile(cb, lo_q)), float(np.nanpercentile(cb, hi_q))],
            norm_ratio=float(np.linalg.norm(m) / tnorm) if tnorm > 0 else None,
            norm_ratio_interval=[float(np.nanpercentile(rb, lo_q)),
                                 float(np.nanpercentile(rb, hi_q))],
            # Probability mass of the bootstrap on the uphill side (cosine > 0).
            uphill_fraction=float(np.mean(cb > 0)))
    # A reference for how well the truth itself is determined: the cosine of the truth with
    # its own bootstrap resamples.
    self_cos = _cos(t_boot, truth[None])
    return dict(
        window=K,
        truth=dict(gradient=truth, gradient_se=truth_se, nonfinite_episodes=bad_truth,
                   steps=steps, fractions=list(fractions), reference=ref,
                   by_step=[dict(fraction=f, step=steps[i], gradient=truth_all[i][0],
                                 gradient_se=truth_all[i][1], relative_difference=rel_diff[i])
                            for i, f in enumerate(fractions)],
                   stable=bool(stable),
                   self_cosine_interval=[float(np.nanpercentile(self_cos, lo_q)), 1.0]),
        mean_return=float(np.mean(returns)),
        mean_return_se=float(np.std(returns, ddof=1) / math.sqrt(len(returns))),
        estimators=out)
