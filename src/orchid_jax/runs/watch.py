"""Watching a run as it goes: TensorBoard event files and Weights & Biases runs.

A training run calls ``progress_fn(env_steps, metrics, designs)`` once per update, after the
chunk that computed it (:func:`orchid_jax.runs.runner.run_training`): ``metrics`` maps each
quantity of metrics.csv (and ``env_steps_per_second``) to its values over the seeds,
``designs`` each design parameter to its values over the seeds (SI units). The call after
the final evaluation carries ``eval_return`` alone. A search calls ``trial_fn(study, trial,
metrics, design)`` once per finished trial (:func:`orchid_jax.search.baselines.run_search`).

:class:`Watch` is both callbacks for the two sinks:

- TensorBoard: ``LOGDIR/seed<k>/``, one TensorBoard run per seed (so the seeds overlay in
  one chart), written with TensorBoard's own event writer (no TensorFlow). A training run's
  x axis is env steps per seed; a search's is the trial number of study k.
- W&B: one run, ``<tag>/seed<k>`` against ``env_steps`` (a search: ``trial``); offline
  (``WANDB_MODE=offline``) it lands in ``RUN_DIR/wandb/`` for ``wandb sync``.

Resume: ``RUN_DIR/watch.json`` names the sinks, so a resumed run writes to the same ones.
The first event a session writes into a seed's TensorBoard run is a restart marker at its
step (TensorBoard's ``SessionLog.START``, as tensorboardX's ``purge_step``): TensorBoard then
drops whatever an interrupted session had written at that step and after, so the rows past
the checkpoint appear once. W&B, which cannot take rows back, keeps the same run id, and
``watch.json`` records the last training step sent to it: the resumed session does not send
those rows again (a resumed run computes the same rows).
"""

from __future__ import annotations

import importlib.util
import json
import pathlib
import secrets
import time
from typing import Mapping, Optional

import numpy as np

from orchid_jax.runs import rundir

__all__ = ["MissingExtra", "require", "Watch", "TensorBoardSink", "WandbSink", "open_watch",
           "STATE_FILE"]

STATE_FILE = "watch.json"
#: metrics.csv column (or progress key) -> TensorBoard tag; other keys go under "train/".
TAGS = {
    "episode_return": "train/episode_return", "eval_return": "eval/return",
    "episodes": "train/episodes", "mean_reward": "train/mean_reward",
    "grad_norm_actor": "grad_norm/actor", "grad_norm_critic": "grad_norm/critic",
    "grad_norm_design": "grad_norm/design", "loss": "loss/total", "actor_loss": "loss/actor",
    "critic_loss": "loss/critic", "entropy": "loss/entropy",
    "env_steps_per_second": "perf/env_steps_per_second",
    "score": "search/score", "env_steps": "search/env_steps",
}
_EXTRAS = {"tensorboard": ("tensorboard", "TensorBoard logging"),
           "wandb": ("wandb", "Weights & Biases logging")}


class MissingExtra(ValueError):
    """An optional package is not installed (the message names the pip extra)."""


def require(extra: str) -> None:
    """Check that the package of an optional extra can be imported, without importing it.

    Args:
      extra: "tensorboard" or "wandb".

    Raises:
      MissingExtra: naming ``pip install 'orchid_jax[extra]'``.
    """
    module, what = _EXTRAS[extra]
    if importlib.util.find_spec(module) is None:
        raise MissingExtra(f"{what} needs the {module} package, which is not installed: "
                           f"pip install 'orchid_jax[{extra}]'")


def scalars(metrics: Mapping, designs: Mapping, seed: int) -> dict[str, float]:
    """The finite values of seed ``seed`` in one progress row, by TensorBoard tag."""
    out = {}
    for key, val in metrics.items():
        if key == "update":
            continue
        x = np.asarray(val, np.float64)
        x = x[seed] if x.ndim else x
        out[TAGS.get(key, f"train/{key}")] = float(x)
    for name, val in designs.items():
        val = np.asarray(val, np.float64)
        out[f"design/{name}"] = float(val[seed] if val.ndim else val)
    return {k: v for k, v in out.items() if np.isfinite(v)}


class TensorBoardSink:
    """Scalars into ``logdir/seed<k>/`` event files, one writer per seed and session.

    Args:
      logdir: the TensorBoard log directory.
    """

    def __init__(self, logdir):
        require("tensorboard")
        self.logdir = pathlib.Path(logdir)
        self._writers: dict[int, object] = {}

    def write(self, seed: int, step: int, values: Mapping[str, float],
              restart: bool = False) -> None:
        """Add ``values`` at ``step`` to seed ``seed``'s run.

        Args:
          restart: when this is the session's first event for the seed, mark a restart at
            ``step`` first (TensorBoard drops earlier sessions' events at ``step`` and after).
        """
        from tensorboard.compat.proto import event_pb2, summary_pb2
        from tensorboard.summary.writer.event_file_writer import EventFileWriter

        w = self._writers.get(seed)
        if w is None:
            w = self._writers[seed] = EventFileWriter(str(self.logdir / f"seed{seed}"))
            if restart:
                w.add_event(event_pb2.Event(
                    wall_time=time.time(), step=int(step),
                    session_log=event_pb2.SessionLog(status=event_pb2.SessionLog.START)))
        summary = summary_pb2.Summary(value=[summary_pb2.Summary.Value(tag=t, simple_value=v)
                                             for t, v in values.items()])
        w.add_event(event_pb2.Event(wall_time=time.time(), step=int(step), summary=summary))

    def flush(self) -> None:
        for w in self._writers.values():
            w.flush()

    def close(self) -> None:
        for w in self._writers.values():
            w.close()
        self._writers.clear()


class WandbSink:
    """One W&B run for the whole orchid_jax run: ``<tag>/seed<k>`` against ``step_metric``,
    one history row per step (every seed's values together).

    Args:
      project: the W&B project.
      run_dir: the run directory (W&B's files go to ``run_dir/wandb/``).
      run_id: the W&B run id (the same id continues a run).
      step_metric: the x axis of every value ("env_steps" or "trial").
      config: the run's settings, shown by W&B.
      logged_step: the last training step an earlier session of this run sent; training
        rows up to it are not sent again.
      on_logged: called with the step of each training row sent (to record it).
    """

    def __init__(self, project: str, run_dir, run_id: str, step_metric: str,
                 config: Optional[dict] = None, logged_step: Optional[int] = None,
                 on_logged=None):
        require("wandb")
        import wandb

        self.step_metric, self.logged_step, self.on_logged = step_metric, logged_step, on_logged
        self._row: dict = {}
        self._training = False
        try:
            self.run = wandb.init(project=project, dir=str(run_dir), id=run_id,
                                  resume="allow", name=pathlib.Path(run_dir).resolve().name,
                                  config=config or {},
                                  settings=wandb.Settings(console="off", silent=True,
                                                          x_disable_stats=True))
        except Exception as e:  # no network, no API key: one line, with the way out
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise ValueError(f"W&B cannot start ({first}); set WANDB_MODE=offline to log "
                             "without a network") from None
        self.run.define_metric(step_metric)
        self.run.define_metric("*", step_metric=step_metric)

    def write(self, seed: int, step: int, values: Mapping[str, float],
              restart: bool = False) -> None:
        """Add seed ``seed``'s ``values`` to the row of ``step`` (sent by :meth:`flush`).

        Args:
          restart: a training row: skipped when an earlier session sent its step already.
        """
        if restart and self.logged_step is not None and step <= self.logged_step:
            return
        if self._row and self._row[self.step_metric] != int(step):
            self.flush()
        self._row.setdefault(self.step_metric, int(step))
        self._row.update({f"{t}/seed{seed}": v for t, v in values.items()})
        self._training = self._training or restart

    def flush(self) -> None:
        if not self._row:
            return
        row, training, self._row, self._training = self._row, self._training, {}, False
        self.run.log(row)
        if training and self.on_logged is not None:
            self.on_logged(row[self.step_metric])

    def close(self, exit_code: int = 0) -> None:
        self.flush()
        self.run.finish(exit_code=exit_code)


class Watch:
    """The sinks of one run, as its ``progress_fn`` (training) and ``trial_fn`` (search).

    Args:
      sinks: :class:`TensorBoardSink` / :class:`WandbSink` objects.
    """

    def __init__(self, sinks):
        self.sinks = list(sinks)
        #: the run's exit code, which W&B records at close (None: it did not end: 1)
        self.exit_code: Optional[int] = None

    def __call__(self, env_steps: int, metrics: Mapping, designs: Mapping) -> None:
        """One update's row (values over seeds), at ``env_steps`` per seed."""
        seeds = max((np.size(v) for v in (*metrics.values(), *designs.values())), default=1)
        training = "update" in metrics  # not the evaluation at the end, whose design is
        for s in range(seeds):  # the last update's, already written
            values = scalars(metrics, designs if training else {}, s)
            for sink in self.sinks:
                sink.write(s, env_steps, values, restart=training)
        for sink in self.sinks:
            sink.flush()

    def trial(self, study: int, trial: int, metrics: Mapping, design: Mapping) -> None:
        """One finished trial of study ``study``, at step ``trial``.

        Trials are never written twice (each is told once), so no restart marker: several
        workers may write into the same log directory.
        """
        values = scalars(metrics, design, 0)
        for sink in self.sinks:
            sink.write(study, trial, values)
            sink.flush()

    def close(self) -> None:
        code = 1 if self.exit_code is None else self.exit_code
        for sink in self.sinks:
            if isinstance(sink, WandbSink):
                sink.close(code)
            else:
                sink.close()


def open_watch(out, logdir=None, wandb_project: Optional[str] = None, *, resume: bool = False,
               search: bool = False, config: Optional[dict] = None) -> Optional[Watch]:
    """The sinks of the run in ``out``; on resume, those its ``watch.json`` names.

    Args:
      out: the run directory (it must exist).
      logdir: TensorBoard log directory (None: none, or on resume the stored one).
      wandb_project: W&B project (None: none, or on resume the stored one).
      resume: continue the sinks recorded in ``out/watch.json``.
      search: the run is a design search (W&B's x axis is the trial number).
      config: the run's settings for W&B.

    Returns:
      the :class:`Watch`, or None when there is nothing to write to.

    Raises:
      MissingExtra: a sink's package is not installed.
    """
    out = pathlib.Path(out)
    state = {}
    if resume and (out / STATE_FILE).is_file():
        try:
            state = json.loads((out / STATE_FILE).read_text())
        except ValueError:
            raise ValueError(f"{out / STATE_FILE} is corrupt") from None
    if logdir is not None:
        state["tensorboard"] = str(pathlib.Path(logdir).resolve())
    if wandb_project is not None:
        old = state.get("wandb") or {}
        same = old.get("project") == wandb_project
        state["wandb"] = old if same else dict(project=wandb_project, id=secrets.token_hex(4))
    if state.get("tensorboard"):
        require("tensorboard")
    if state.get("wandb"):
        require("wandb")
    if not state:
        return None
    rundir.atomic_write_json(out / STATE_FILE, state)
    sinks = []
    if state.get("tensorboard"):
        sinks.append(TensorBoardSink(state["tensorboard"]))
    if state.get("wandb"):
        w = state["wandb"]

        def logged(step):  # so that a resumed session does not send this row again
            w["step"] = int(step)
            rundir.atomic_write_json(out / STATE_FILE, state)

        sinks.append(WandbSink(w["project"], out, w["id"], "trial" if search else "env_steps",
                               config, logged_step=w.get("step"), on_logged=logged))
    return Watch(sinks)
