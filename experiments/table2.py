"""Table II: the balancer's default design against ORCHID's, and re-stabilising after pushes.

Design and reward: the ``fixed`` cell (default design: chassis 226 g, upright 28 cm) and the
``orchid`` cell of the balancer (the fig3 cells), per controller: final design (median and
range over seeds) and sim reward (final evaluation return, mean over seeds, as the paper's
"avg over 10 runs"), beside the paper's 226 g / 28 cm / 102 and 404 g / 17 cm / 967.

Perturbations (the paper's real-robot "re-stabilising after external perturbations", never
seen in training): each trained policy on its own design runs full 20 s episodes in which
the upright is pushed ``PUSHES`` times at random instants (uniform in [2 s, 18 s]) by a
horizontal force on the upright body's centre of mass (``mjx.Data.xfrc_applied``) held for
``PUSH_STEPS`` control steps, random sign; the force is impulse / duration, for a fixed,
design-independent sweep of impulses (N s). Survival = the episode never terminates (pitch
within 0.4 rad and axle within 2 m). The same random push times, signs and initial states
are used for every design (common random numbers). The paper's prototype success rates
(7 % vs 83 %) were measured on the real robot, so they are beside, not comparable.

Each controller also has a ``recommended`` row: the library's defaults as a user runs them
(``python -m orchid_jax.train --env balancer --controller C``; the "analytic" design
estimator, see ``orchid_jax.train.RECOMMENDED_ESTIMATOR``), fig3's ``recommended`` cells.

    python experiments/table2.py [--quick]     # quick: the PID cells only
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from common import Cell  # noqa: E402

SCRIPT = "experiments/table2.py"
ENV = "balancer"
IMPULSES = (0.0, 0.01, 0.02, 0.05, 0.1)  # N s, chosen before looking at any result
PUSHES, PUSH_STEPS = 3, 5
EPISODES = {"full": 32, "quick": 4}
PAPER = dict(fixed=dict(chassis_mass=226, upright_length=28, reward=102, success=7),
             orchid=dict(chassis_mass=404, upright_length=17, reward=967, success=83))
LABELS = {"fixed": "default (fixed)", "orchid": "ORCHID (paper's estimator)",
          "recommended": "recommended (library defaults)"}


def cells_for(ctrls):
    """The table's rows: default, ORCHID and recommended per controller."""
    return [Cell(ENV, c, m) for c in ctrls for m in ("fixed", "orchid", "recommended")]


def row_name(cell: Cell) -> str:
    return "-".join(x for x in (cell.method, cell.variant) if x)


def load_actor(run_dir: pathlib.Path):
    from orchid_jax.runs import rundir

    tree, _ = rundir.load_checkpoint(run_dir / "checkpoint.msgpack")
    return tree["params"]["actor"]


def survival(controller: str, actor, designs, impulses, episodes: int, seed: int = 12345):
    """Fraction of pushed episodes that survive, per impulse; and their mean return.

    Args:
      controller: "mlp" or "pid".
      actor: actor parameters with a leading seed axis.
      designs: (seeds, n) designs in SI units.
      impulses: push impulses in N s.
      episodes: episodes per seed and impulse.

    Returns:
      (survived, returns): arrays of shape (impulses, seeds, episodes).
    """
    import jax
    import jax.numpy as jnp

    from orchid_jax.train import TrainConfig, Trainer

    trainer = Trainer(TrainConfig.for_env(ENV, controller, method="fixed"))
    env, policy, obj = trainer.env, trainer.objective.policy, trainer.objective
    body = env.model.mj_model.body("upright").id
    T = env.episode_length
    lo, hi = int(2.0 / env.dt), int(18.0 / env.dt)

    def episode(actor_p, v, key, impulse):
        sys_ = env.system(v)
        k0, kt, ks = jax.random.split(key, 3)
        c0 = obj.init_carry(sys_, k0)
        starts = jax.random.randint(kt, (PUSHES,), lo, hi)
        signs = jnp.where(jax.random.bernoulli(ks, 0.5, (PUSHES,)), 1.0, -1.0)
        force = impulse / (PUSH_STEPS * env.dt)

        def step(c, t):
            carry, ret, alive = c
            active = jnp.logical_and(t >= starts, t < starts + PUSH_STEPS)
            fx = force * jnp.sum(jnp.where(active, signs, 0.0))
            data = carry.state.data
            xfrc = jnp.zeros_like(data.xfrc_applied).at[body, 0].set(fx)
            state = carry.state.replace(data=data.replace(xfrc_applied=xfrc))
            mean, _, pc = policy.apply(actor_p, state.obs, carry.policy_carry, env.dt)
            nxt = env.step(sys_, state, jnp.tanh(mean))
            ret = ret + jnp.where(alive, nxt.reward, 0.0)
            alive = jnp.logical_and(alive, jnp.logical_not(nxt.terminated))
            return (carry.replace(state=nxt, policy_carry=pc), ret, alive), None

        init = (c0, jnp.zeros((), c0.state.obs.dtype), jnp.ones((), bool))
        (_, ret, alive), _ = jax.lax.scan(step, init, jnp.arange(T))
        return alive, ret

    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    per_ep = jax.vmap(episode, in_axes=(None, None, 0, None))
    per_seed = jax.vmap(per_ep, in_axes=(0, 0, None, None))
    per_imp = jax.jit(jax.vmap(per_seed, in_axes=(None, None, None, 0)))
    alive, ret = per_imp(actor, jnp.asarray(designs, jnp.float32), keys,
                         jnp.asarray(impulses, jnp.float32))
    return np.asarray(alive), np.asarray(ret)


def design_stats(summary, name):
    vals = np.array([d[name] for d in summary["design"]])
    return np.median(vals), vals.min(), vals.max()


def report(args, ctrls, wall_s, surv):
    loaded = {cell: common.load_cell(args.results, args.mode, cell) for cell in cells_for(ctrls)}
    lines = [common.header("Table II: balancer, default design vs ORCHID's", args.mode,
                           args.argv, wall_s, list(loaded.values()), SCRIPT,
                           args.results)]
    lines += ["Design: median over seeds [min–max]. Sim reward: final evaluation return, mean "
              "over seeds [max]. Paper: Table II (its baseline was trained with the PID "
              "controller; the paper does not say which controller ORCHID's row used).", "",
              "| controller | design | chassis mass (g) | upright length (cm) | sim reward | "
              "paper: mass / length / reward |", "|---|---|---|---|---|---|"]
    for cell, s in loaded.items():
        c, label = cell.controller, LABELS[row_name(cell)]
        p = PAPER["fixed" if cell.method == "fixed" else "orchid"]
        paper = f"{p['chassis_mass']} g / {p['upright_length']} cm / {p['reward']}"
        if s is None:
            lines.append(f"| {c} | {label} | pending | | | {paper} |")
            continue
        mm, ml, mh = design_stats(s, "chassis_mass")
        lm, ll, lh = design_stats(s, "upright_length")
        r = [x for x in s["eval_return"] if x is not None]
        lines.append(f"| {c} | {label} | {1e3 * mm:.0f} [{1e3 * ml:.0f}–{1e3 * mh:.0f}] | "
                     f"{1e2 * lm:.1f} [{1e2 * ll:.1f}–{1e2 * lh:.1f}] | "
                     f"{np.mean(r):.1f} [{np.max(r):.1f}] | {paper} |")
    lines += ["", f"Perturbations: {PUSHES} pushes per 1000-step episode (20 s), each a "
              f"horizontal force on the upright held for "
              f"{PUSH_STEPS} steps (0.1 s), random instants in [2 s, 18 s] and signs; "
              f"{EPISODES[args.mode]} episodes per seed and impulse. Survival: % of episodes "
              "that never terminate (all seeds pooled). Paper: % of successful runs of the "
              "real prototype (7 % default, 83 % ORCHID's design).", "",
              "| controller | design | " + " | ".join(f"{i:g} N s" for i in IMPULSES) + " |",
              "|---|---|" + "---|" * len(IMPULSES)]
    for cell in loaded:
        c, label = cell.controller, LABELS[row_name(cell)]
        if cell not in surv:
            lines.append(f"| {c} | {label} | pending |" + " |" * (len(IMPULSES) - 1))
            continue
        alive = surv[cell][0]
        lines.append(f"| {c} | {label} | " + " | ".join(
            f"{100 * alive[i].mean():.0f} %" for i in range(len(IMPULSES))) + " |")
    lines.append("")
    common.write_text(args.results / "table2.md", "\n".join(lines))
    return loaded


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--controller", action="append", choices=("mlp", "pid"), default=None,
                   help="controller(s) (default: both in full mode, pid in quick mode)")
    args = common.parse_common(p, default_envs=(ENV,), quick_envs=(ENV,))
    ctrls = tuple(args.controller or (("pid",) if args.quick else ("pid", "mlp")))
    t0 = time.perf_counter()
    surv = {}
    for cell in cells_for(ctrls):
        if not args.report_only:
            common.run_cell(args.results, args.mode, cell, quiet=args.quiet)
        s = common.load_cell(args.results, args.mode, cell)
        if s is None:
            continue
        run_dir = common.cell_dir(args.results, args.mode, cell)
        names = list(s["design_default"])
        designs = np.array([[d[n] for n in names] for d in s["design"]])
        surv[cell] = survival(cell.controller, load_actor(run_dir), designs, IMPULSES,
                              EPISODES[args.mode])
        report(args, ctrls, time.perf_counter() - t0, surv)
    report(args, ctrls, time.perf_counter() - t0, surv)
    raw = {f"{cell.controller}-{row_name(cell)}": dict(
        survived=a.mean(axis=(1, 2)).tolist(), impulses=list(IMPULSES),
        episodes=EPISODES[args.mode], seeds=int(a.shape[1])) for cell, (a, _) in surv.items()}
    from orchid_jax.runs import rundir

    rundir.atomic_write_json(args.results / "raw" / args.mode / "table2_perturbation.json", raw)
    print(f"wrote {args.results / 'table2.md'}")


if __name__ == "__main__":
    main()
