"""The progress callbacks of the run API: what a run tells a notebook or a logger as it goes.

``progress_fn(env_steps, metrics, designs)`` (Brax's ``progress_fn(num_steps, metrics)``,
with the designs) is called by :func:`orchid_jax.runs.runner.run_training` once per update,
after the chunk of updates that computed it, on the process that writes the run files:

- ``env_steps``: env steps per seed at the end of the update;
- ``metrics``: ``update`` (1-based) and, over the seeds (arrays of shape (seeds,)), each
  quantity of metrics.csv: ``episode_return`` (NaN until an episode has finished),
  ``episodes``, the gradient norms and losses; and ``env_steps_per_second`` (all seeds
  together, over the chunk);
- ``designs``: each design parameter's name -> its values over the seeds (SI units).

After the final evaluation it is called once more at the last ``env_steps`` with
``metrics = {"eval_return": (seeds,)}`` and the final designs.

``trial_fn(study, trial, metrics, design)`` is called by
:func:`orchid_jax.search.baselines.run_search` once per finished trial (study k, Optuna's
trial number) with ``metrics = {"score", "env_steps"}`` and the trained design's values.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

ProgressFn = Callable[[int, Mapping[str, object], Mapping[str, np.ndarray]], None]
TrialFn = Callable[[int, int, Mapping[str, float], Mapping[str, float]], None]


def report_updates(progress_fn: ProgressFn, m: Mapping[str, np.ndarray], first_update: int,
                   count: int, names: Sequence[str], columns: Sequence[str],
                   env_steps_per_second: float) -> None:
    """Call ``progress_fn`` for the first ``count`` updates of a chunk's metrics.

    Args:
      progress_fn: the callback.
      m: the chunk's metrics, leaves of shape (seeds, chunk updates, ...).
      first_update: 0-based index of the chunk's first update in the run.
      count: updates to report (fewer than the chunk's after a non-finite stop).
      names: the design parameters' names, in the design space's order.
      columns: the per-seed quantities of ``m`` to report (besides the return and episodes).
      env_steps_per_second: the chunk's throughput, all seeds together.
    """
    for i in range(count):
        metrics = dict(update=first_update + i + 1,
                       episode_return=np.asarray(m["episode_return"][:, i], np.float64),
                       episodes=np.asarray(m["episodes"][:, i]),
                       **{k: np.asarray(m[k][:, i], np.float64) for k in columns},
                       env_steps_per_second=float(env_steps_per_second))
        designs = {n: np.asarray(m["design"][:, i, j], np.float64) for j, n in enumerate(names)}
        progress_fn(int(m["env_steps"][0, i]), metrics, designs)


def report_eval(progress_fn: ProgressFn, env_steps: int, eval_return: np.ndarray,
                final: np.ndarray, names: Sequence[str]) -> None:
    """The last call: the evaluation return of every seed at its final design ``final``
    (shape (seeds, n))."""
    progress_fn(int(env_steps), dict(eval_return=np.asarray(eval_return, np.float64)),
                {n: np.asarray(final[:, j], np.float64) for j, n in enumerate(names)})
