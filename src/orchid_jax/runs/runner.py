"""Running a configuration for several seeds in chunks: progress, run files, NaN stops.

The chunks call the same ``Trainer.init``/``run``/``evaluate`` as the pure ``train(key)``
with the same key schedule, so a CLI run and ``jax.vmap(make_train(cfg))`` agree.
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys
import time
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np

from orchid_jax.runs import checkpoint
from orchid_jax.runs import hosts
from orchid_jax.runs import metrics_log
from orchid_jax.runs import progress
from orchid_jax.runs import rundir
from orchid_jax.runs import tables
from orchid_jax.learn.seeds import first_solved, seed_keys
from orchid_jax.compile import program_store
from orchid_jax.compile import compiler
from orchid_jax.learn.trainer import TRACED_HYPERPARAMETERS, Trainer, TrainConfig

LOSS_COLUMNS = ("grad_norm_actor", "grad_norm_critic", "grad_norm_design", "loss",
                "actor_loss", "critic_loss", "entropy", "mean_reward")
CHECK_ORDER = ("loss", "actor_loss", "critic_loss", "entropy", "grad_norm_actor",
               "grad_norm_critic", "grad_norm_design", "design")


def chunk_length(num_updates: int, chunks: int) -> int:
    """Largest divisor of num_updates not above num_updates / chunks (at least 1)."""
    target = max(1, num_updates // max(1, chunks))
    for c in range(target, 0, -1):
        if num_updates % c == 0:
            return c
    return 1


def run_training(cfg: TrainConfig, out, *, seeds: int = 1, base_seed: int = 0,
                 design_init=None, progress_every: int = 20, quiet: bool = False,
                 argv=(), extra_summary=None, resume: bool = False,
                 devices: Optional[int] = None,
                 progress_fn: Optional[progress.ProgressFn] = None,
                 draw: Optional[Callable[[pathlib.Path], Any]] = None) -> int:
    """Train ``seeds`` seeds of ``cfg`` together and write the run files into ``out``.

    Args:
      resume: continue the run in ``out`` from its checkpoint (the other arguments must be
        those of its config.json; see :mod:`orchid_jax.runs.checkpoint`).
      devices: split the seeds over this many devices (None: all JAX sees, see
        :func:`orchid_jax.runs.hosts.device_count`); with several processes, each trains
        its share and process 0 writes the files.
      progress_fn: called as ``progress_fn(env_steps, metrics, designs)`` for every update
        and after the final evaluation (see :mod:`orchid_jax.runs.progress`), before the
        chunk's checkpoint is saved; on process 0 only.
      draw: ``draw(out)`` after the final files are written: the run's pictures from its
        files (the command line passes :func:`orchid_jax.viz.plots.write_curves`; the run
        layer draws nothing itself).

    Returns:
      the process exit code (0 ok, 1 stopped on a non-finite value).

    Raises:
      orchid_jax.runs.rundir.CheckpointError: ``resume`` with a missing, corrupt or foreign checkpoint.
    """
    t_start = time.perf_counter()
    program_store.check_settings()  # before the run directory is made
    out = pathlib.Path(out)
    writer = hosts.is_writer()
    quiet = quiet or not writer
    if writer:
        out.mkdir(parents=True, exist_ok=True)
    sharding = hosts.batch_sharding(seeds, devices)
    trainer = Trainer(cfg)
    env, space = trainer.env, trainer.space
    keys = seed_keys(base_seed, seeds)
    k_init, k_eval = jax.vmap(jax.random.split, out_axes=1)(keys)
    v0 = np.broadcast_to(space.default if design_init is None else np.asarray(design_init),
                         (seeds, space.size)).astype(np.float32)
    run_config = rundir.run_config(
        cfg, seeds=seeds, base_seed=base_seed, design_init=v0.tolist(),
        num_updates=cfg.num_updates, steps_per_update=cfg.steps_per_update,
        progress_every=progress_every, argv=list(argv))
    n_up = cfg.num_updates
    clen = chunk_length(n_up, progress_every)
    done = 0
    if resume:
        stored, done = checkpoint.read(out, run_config)
        if done % clen or done > n_up:
            raise rundir.CheckpointError(f"the checkpoint in {out} is at update {done}, not at the "
                                     f"end of a chunk of {clen} updates of this run")
    elif writer:
        rundir.write_config(out, run_config)

    def save(state):  # every process gathers, process 0 writes
        state = hosts.to_host(state)
        if writer:
            checkpoint.save(out, state, run_config)
        return state

    if not quiet:
        print(f"[{cfg.env}/{cfg.controller}/{cfg.method}/{cfg.estimator}] {seeds} seed(s) on "
              f"{hosts.used(sharding)} device(s), {n_up} updates of "
              f"{cfg.steps_per_update} env steps each", flush=True)
    progs = _programs(trainer, k_init[0], v0[0], k_eval[0], seeds, clen, sharding, quiet)
    init_fn, run_fn, eval_fn, ts_spec = progs.init, progs.run, progs.evaluate, progs.state
    compile_s = progs.compile_s
    if resume:
        ts = checkpoint.restore(stored, ts_spec, out)
    else:
        ts = jax.tree.map(lambda *xs: jnp.stack(xs),
                          *(init_fn(k_init[s], v0[s]) for s in range(seeds)))
    if sharding is not None:
        ts = hosts.put(jax.tree.map(np.asarray, ts), sharding)

    def evaluate(params):
        return np.stack([np.asarray(eval_fn(jax.tree.map(lambda x: x[s], params), k_eval[s]))
                         for s in range(seeds)])

    names = list(space.names)
    header = ["seed", "update", "env_steps", "episode_return", "episodes", *names,
              *LOSS_COLUMNS]
    rows: list[list] = []
    if writer and resume:  # drop what a killed run appended after its checkpoint
        rows = metrics_log.cut(out / "metrics.csv", header, done)
    elif writer:
        metrics_log.start(out / "metrics.csv", header)
    curves = np.full((seeds, n_up), np.nan)
    for r in rows:
        curves[r[0], r[1] - 1] = float(r[3] or "nan")
    if resume and not quiet:
        print(f"resuming {out} at update {done} of {n_up}", flush=True)
    t_run = time.perf_counter()
    chunk_times = [np.nan] * (done // clen)  # wall times before a resume are not known
    good_ts = ts
    for c in range(done // clen, n_up // clen):
        t = time.perf_counter()
        ts, m = run_fn(ts)
        m = hosts.to_host(m)  # leaves: (seeds, clen, ...)
        chunk_times.append(time.perf_counter() - t)
        elapsed = time.perf_counter() - t_run
        bad = ~m["finite"]
        stop_at = clen
        if bad.any():
            stop_at = int(np.nonzero(bad.any(axis=0))[0][0])
        rows = []
        for s in range(seeds):
            for i in range(stop_at):
                u = c * clen + i
                curves[s, u] = m["episode_return"][s, i]
                rows.append([s, u + 1, int(m["env_steps"][s, i]),
                             float(m["episode_return"][s, i]), int(m["episodes"][s, i]),
                             *map(float, m["design"][s, i]),
                             *(float(m[k][s, i]) for k in LOSS_COLUMNS)])
        if writer:
            metrics_log.append(out / "metrics.csv", sorted(rows, key=lambda r: (r[1], r[0])))
            if progress_fn is not None:
                progress.report_updates(progress_fn, m, c * clen, stop_at, names, LOSS_COLUMNS,
                                        seeds * clen * cfg.steps_per_update / chunk_times[-1])
        save(good_ts if bad.any() else ts)
        if bad.any():
            seed = int(np.nonzero(bad[:, stop_at])[0][0])
            # the design the failing update's rollouts ran at: the one before its step
            used = (m["design"][seed, stop_at - 1] if stop_at else np.asarray(space.bound(
                jnp.asarray(hosts.to_host(good_ts.params["design"])[seed]))))
            msg = _nonfinite_message(m, seed, stop_at, c * clen + stop_at + 1, out,
                                     cfg.steps_per_update, space, used)
            if writer:
                rundir.atomic_write_json(out / "summary.json", dict(
                    _summary_base(cfg, trainer, seeds), status="nonfinite", error=msg,
                    wall_time_s=time.perf_counter() - t_start,
                    compile_time_s=compile_s))
                if draw:
                    draw(out)
            print(f"error: {msg}", file=sys.stderr)
            return 1
        good_ts = ts
        if not quiet:
            print(_progress_line(m, space, n_up * cfg.steps_per_update, elapsed), flush=True)
    run_s = time.perf_counter() - t_run
    ts = save(ts)  # on the host from here on
    if not writer:
        return 0
    params = Trainer.selected(ts)  # what the run returns
    returns = evaluate(params)
    final = np.asarray(jax.vmap(space.bound)(params["design"]), np.float64)
    final = np.clip(final, space.lower, space.upper)
    for s in range(seeds):
        rundir.atomic_write_text(out / f"design_seed{s}.xml", env.to_mjcf(final[s]))
    if progress_fn is not None:
        progress.report_eval(progress_fn, n_up * cfg.steps_per_update, returns.mean(axis=1),
                             final, names)
    summary = dict(
        _final_summary(trainer, seeds, returns, final, curves,
                       np.repeat(np.cumsum(chunk_times), clen)),
        wall_time_s=time.perf_counter() - t_start, compile_time_s=compile_s, run_time_s=run_s,
        resumed_at_update=done if resume else None,
        **({} if ts.best is None else dict(
            selected_update=np.asarray(ts.best.update).tolist(),
            selected_score=np.asarray(ts.best.score, np.float64).tolist(),
            selection_env_steps=cfg.selection_env_steps)),
        devices=hosts.used(sharding), processes=jax.process_count())
    if extra_summary:
        summary.update(extra_summary)
    rundir.atomic_write_json(out / "summary.json", summary)
    if draw:
        draw(out)
    if not quiet:
        tables.print_table(summary, space)
    return 0


def _final_summary(trainer: Trainer, seeds: int, returns, final, curves,
                   chunk_end_wall) -> dict:
    """summary.json of a finished run, up to its timings: evaluation, designs, solved.

    Args:
      returns: evaluation returns, shape (seeds, episodes).
      final: final designs, shape (seeds, n).
      curves: each update's finished-episode return, shape (seeds, updates).
      chunk_end_wall: wall seconds at the end of each update's chunk (NaN before a resume).
    """
    cfg, env, space = trainer.cfg, trainer.env, trainer.space
    solved_idx = [first_solved(curves[s], env.solved_threshold) for s in range(seeds)]
    return dict(
        _summary_base(cfg, trainer, seeds), status="ok",
        eval_return=returns.mean(axis=1), eval_returns=returns,
        design=[space.as_dict(final[s]) for s in range(seeds)],
        env_steps=cfg.num_updates * cfg.steps_per_update,
        env_steps_total=cfg.num_updates * cfg.steps_per_update * seeds,
        solved=[bool(r >= env.solved_threshold) for r in returns.mean(axis=1)],
        first_solved_env_steps=[None if i is None else (i + 1) * cfg.steps_per_update
                                for i in solved_idx],
        first_solved_wall_s=[None if i is None else float(chunk_end_wall[i])
                             for i in solved_idx])


@dataclasses.dataclass(frozen=True)
class _Programs:
    """A run's three compiled programs, its batched state's shapes and the compile time."""

    init: compiler.Program
    run: compiler.Program
    evaluate: compiler.Program
    state: object
    compile_s: float


def _programs(trainer: Trainer, k_init, v0, k_eval, seeds: int, clen: int, sharding,
              quiet: bool) -> _Programs:
    """Compile (or load) the initialisation, training-chunk and evaluation programs.

    Initialisation and evaluation run seed by seed: their programs serve any seed count.
    """
    about = program_description(trainer.cfg, trainer.env)
    # The chunk and the evaluation take learning rates and clipping from the optimizer
    # state: runs that differ only in those share them (a learning-rate sweep compiles once).
    shared = about and dict(about, config={k: v for k, v in about["config"].items()
                                           if k not in TRACED_HYPERPARAMETERS})
    with compiler.Compiler(quiet=quiet) as comp:
        init_fn = comp.add("initialisation", trainer.init, (k_init, v0), description=about)
        ts_spec = jax.tree.map(lambda x: jax.ShapeDtypeStruct((seeds, *x.shape), x.dtype),
                               init_fn.out_shapes)
        # every seed has done as many updates as seed 0: one unbatched count for run's snapshots
        run_fn = comp.add("training chunk",
                          lambda ts: jax.vmap(lambda s: trainer.run(s, clen, ts.update[0]))(ts),
                          (ts_spec,), sharding,
                          description=shared and dict(shared, chunk_updates=clen, seeds=seeds))
        eval_fn = comp.add("evaluation", trainer.evaluate,
                           (init_fn.out_shapes.params, k_eval), description=shared)
    return _Programs(init_fn, run_fn, eval_fn, ts_spec, comp.wall_s)


def _nonfinite_message(m: dict, seed: int, i: int, update: int, out, steps_per_update: int,
                       space, design) -> str:
    """Which value of seed ``seed`` went non-finite at chunk index ``i`` (update ``update``),
    with the env steps and the design (SI units) that update ran at."""
    what = next((k for k in CHECK_ORDER if not np.all(np.isfinite(m[k][seed, i]))),
                "parameters")
    design_txt = ", ".join(f"{n}={float(x):.6g} {u}" for n, x, u in
                           zip(space.names, design, space.units))
    return (f"update {update} (seed {seed}, env steps {(update - 1) * steps_per_update:,} to "
            f"{update * steps_per_update:,}, design {design_txt}): non-finite {what}; run "
            f"stopped. Files up to update {update - 1} are in {out}. Lower the learning rates "
            f"(lr_actor/lr_critic/lr_design) or the window.")


def _progress_line(m: dict, space, total_steps: int, elapsed: float) -> str:
    """The progress line after a chunk: steps, recent return, mean design, wall time."""
    # "-" until an episode has finished: there is no return to report yet
    recent = (f"{np.nanmean(m['episode_return']):9.2f}"
              if np.isfinite(m["episode_return"]).any() else f"{'–':>9}")
    dmean = m["design"][:, -1].mean(axis=0)
    design_txt = "  ".join(f"{n}={x:.4g} {u}" for n, x, u in
                           zip(space.names, dmean, space.units))
    return (f"  steps {int(m['env_steps'][0, -1]):>10,}/{total_steps:,}"
            f"  return {recent}  {design_txt}  ({elapsed:5.1f} s)")


def program_description(cfg: TrainConfig, env) -> Optional[dict]:
    """What a run's programs compute besides their inputs and orchid_jax's sources, for
    the program cache's key (:mod:`orchid_jax.compile.program_store`): the config, the system's
    MJCF text, design space, step flags and physics (lean step or ``mjx.step``), and the
    source files of its Env class when that lives outside orchid_jax. None (not cached)
    when those files cannot be read."""
    code = program_store.code_digest(type(env))
    if code is None:
        return None
    return dict(config=cfg.to_dict(), env_class=type(env).__qualname__,
                env_code=code, mjcf=env.mjcf(), design_space=env.design_space,
                step_flags=env.step_flags,
                physics="mjx" if env.lean_tree is None else "lean")  # the step in use


def _summary_base(cfg, trainer, seeds):
    space = trainer.space
    return dict(env=cfg.env, method=cfg.method, controller=cfg.controller,
                estimator=cfg.estimator, seeds=seeds,
                critic_conditioning=cfg.critic_conditioning,
                design_default=space.as_dict(space.default),
                design_units=dict(zip(space.names, space.units)),
                solved_threshold=trainer.env.solved_threshold)
