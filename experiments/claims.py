"""The paper's claims, checked against the results files by code: writes results/README.md's
claims section (between the ``claims:start`` / ``claims:end`` markers; the rest of the README
is left as it is).

Each verdict is computed from the cells' summary.json files: full mode as soon as any cell a
claim needs exists in full mode (the others are then listed as pending, and a claim about
every cell can already fail), otherwise quick mode, labelled as such:

1. In every system x controller, ORCHID's median final return >= the fixed baseline's max.
2. ORCHID converges faster than CMA-ES and random search (Table I's definition, see
   table1.py: mean wall seconds to the solved threshold, or to the end of the budget).
3. ORCHID with the PID controller beats the fixed A2C (MLP) baseline in at least 2 of the
   3 systems that have a PID (higher maximum final return, the paper's wording).
4. ORCHID moves the balancer's design toward a shorter upright and a heavier chassis
   (median final design vs the default, for each controller).

Beside the paper's claims, for the library's own defaults (``recommended``, the command a
user runs): its median final return against fixed, CMA-ES and random search per group (with
the per-seed spread), and its time to solved (wall s and env steps) against the two searches,
with the goals the library aims at (highest median everywhere, solved everywhere, at most a
third of a search's env steps).

Where a claim fails the section gives the numbers and a diagnosis computed from them
(saturation at the solved threshold, how far ORCHID's design moved, convergence counts).

    python experiments/claims.py [--results-dir results]
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import common  # noqa: E402
from common import Cell  # noqa: E402
from table1 import convergence  # noqa: E402

START, END = "<!-- claims:start -->", "<!-- claims:end -->"
PID_ENVS = ("cartpole", "pendulum", "balancer")


def pick(results, cells):
    """(mode, {cell: summary}): full mode as soon as any of the cells exists in full mode
    (the missing ones are then pending: quick cells say nothing about the paper), else quick."""
    full = {c: common.load_cell(results, "full", c) for c in cells}
    if any(v is not None for v in full.values()):
        return "full", full
    return "quick", {c: common.load_cell(results, "quick", c) for c in cells}


def returns(s):
    return np.array([x for x in s["eval_return"] if x is not None], float)


def design_shift(s):
    """Median over seeds of |v - v_default| / (range) per parameter, as a percentage."""
    from orchid_jax.envs import make

    space = make(s["env"]).design_space
    shifts = []
    for d in s["design"]:
        v = np.array([d[n] for n in space.names])
        shifts.append(np.abs(v - space.default) / (space.upper - space.lower))
    return 100 * np.median(np.array(shifts), axis=0), list(space.names)


def label(mode, verdict):
    return f"**{verdict}**" + (" (quick-mode evidence only)" if mode == "quick" else "")


def claim1(results):  # noqa: C901 (one table, one diagnosis)
    groups = [(e, c) for e in common.ENVS for c in common.controllers(e)]
    cells = [Cell(e, c, m) for e, c in groups for m in ("fixed", "orchid")]
    mode, got = pick(results, cells)
    rows, fails, pending = [], [], 0
    for e, c in groups:
        f, o = got[Cell(e, c, "fixed")], got[Cell(e, c, "orchid")]
        if f is None or o is None:
            rows.append(f"| {e} | {c} | – | – | pending |")
            pending += 1
            continue
        om, fm = float(np.median(returns(o))), float(np.max(returns(f)))
        ok = om >= fm
        rows.append(f"| {e} | {c} | {om:.1f} | {fm:.1f} | {'holds' if ok else 'fails'} |")
        if not ok:
            shift, names = design_shift(o)
            why = []
            thr = f["solved_threshold"]
            if fm >= thr:
                why.append(f"fixed already solves the task at the default design (its max "
                           f"{fm:.1f} >= threshold {thr:g}), so there is little headroom")
            why.append("ORCHID's design moved a median " + ", ".join(
                f"{x:.1f} % of the {n} range" for x, n in zip(shift, names)) + " from the default")
            if np.all(shift < 5):
                why.append("i.e. barely; likely cause: " + (
                    "the quick budget (16 updates) cannot move a design far, and "
                    if mode == "quick" else "") +
                    "the paper's estimator gives the design a weak gradient (docs/design.md "
                    "section 2: it keeps only the score-function channel through the policy's "
                    "reaction; see results/gradient_check.md)")
            om_f = float(np.median(returns(f)))
            why.append(f"median ORCHID {om:.1f} vs median fixed {om_f:.1f}")
            fails.append(f"{e}/{c}: " + "; ".join(why))
    verdict = ("incomplete" if pending and not fails else
               "supported" if not fails else "not supported")
    out = [f"### 1. ORCHID's median final return >= the fixed baseline's maximum: "
           f"{label(mode, verdict)}", "",
           f"Of {len(groups)} system x controller cells: {len(groups) - pending - len(fails)} "
           f"hold, {len(fails)} fail, {pending} pending ({mode} mode, fig3 cells).", "",
           "| system | controller | ORCHID median | fixed max | verdict |", "|---|---|---|---|---|",
           *rows, ""]
    if fails:
        out += ["Where it fails, from the numbers:", ""] + [f"- {x}." for x in fails] + [""]
    return out


def claim2(results):
    groups = [(e, c) for e in common.ENVS for c in common.controllers(e)]
    cells = [Cell(e, c, m) for e, c in groups for m in ("cmaes", "random", "orchid")]
    mode, got = pick(results, cells)
    rows, fails, budget_only, pending = [], [], [], 0
    for e, c in groups:
        cs = {m: got[Cell(e, c, m)] for m in ("cmaes", "random", "orchid")}
        if any(v is None for v in cs.values()):
            rows.append(f"| {e} | {c} | – | – | – | pending |")
            pending += 1
            continue
        conv = {m: convergence(s) for m, s in cs.items()}
        o = conv["orchid"]
        faster = o["wall"] < conv["cmaes"]["wall"] and o["wall"] < conv["random"]["wall"]
        # a time that is mostly "end of budget" compares budgets, which are unequal by design
        converged = 2 * o["reached"] >= o["n"]
        verdict = "holds" if faster and converged else (
            "budget only" if faster else "fails")
        cell = lambda m: (f"{conv[m]['wall']:.1f} s, {conv[m]['steps']:.3g} steps "
                          f"({conv[m]['reached']}/{conv[m]['n']})")
        rows.append(f"| {e} | {c} | {cell('orchid')} | {cell('cmaes')} | {cell('random')} | "
                    f"{verdict} |")
        if verdict == "budget only":
            budget_only.append(f"{e}/{c}: ORCHID reached the threshold in only "
                               f"{o['reached']}/{o['n']} seeds, so its time is mostly the end "
                               "of its budget, which is by design a quarter of a baseline's "
                               "(B vs 3B search + B refit)")
        if verdict == "fails":
            why = [f"ORCHID reached the threshold in {o['reached']}/{o['n']} seeds"]
            for m in ("cmaes", "random"):
                b = conv[m]
                if b["wall"] <= o["wall"]:
                    why.append(f"{m} converged in {b['wall']:.1f} s (reached "
                               f"{b['reached']}/{b['n']}) vs ORCHID {o['wall']:.1f} s")
                    if b["reached"] and b["steps"] < o["steps"]:
                        why.append(f"{m} needed fewer env steps too ({b['steps']:.3g} vs "
                                   f"{o['steps']:.3g}): a candidate solved the task within its "
                                   "short inner budget, so the design space holds easy designs "
                                   "that the search hit early")
            fails.append(f"{e}/{c}: " + "; ".join(why))
    n_hold = len(groups) - pending - len(fails) - len(budget_only)
    if fails:
        verdict = "not supported"
    elif pending:
        verdict = "incomplete"
    elif budget_only:
        verdict = "supported only where ORCHID converged" if n_hold else \
            "not shown (ORCHID rarely converged; only the budgets differ)"
    else:
        verdict = "supported"
    out = [f"### 2. ORCHID converges faster than CMA-ES and random search: "
           f"{label(mode, verdict)}", "",
           "Mean over seeds of the wall seconds (and env steps) to the solved threshold, or to "
           "the end of the budget for seeds that never reach it (reached/seeds in brackets); "
           "Table I's definition (table1.py). A row counts as evidence only when ORCHID "
           "converged in at least half of its seeds (`budget only` otherwise).", "",
           f"{n_hold} of {len(groups)} cells hold, {len(budget_only)} budget only, "
           f"{len(fails)} fail.", "",
           "| system | controller | ORCHID | CMA-ES | random | verdict |",
           "|---|---|---|---|---|---|", *rows, ""]
    if fails or budget_only:
        out += ["Where it fails or proves nothing, from the numbers:", ""]
        out += [f"- {x}." for x in fails + budget_only] + [""]
    return out


def claim3(results):
    cells = [Cell(e, c, m) for e in PID_ENVS for c, m in (("pid", "orchid"), ("mlp", "fixed"))]
    mode, got = pick(results, cells)
    rows, wins, done = [], 0, 0
    for e in PID_ENVS:
        o, f = got[Cell(e, "pid", "orchid")], got[Cell(e, "mlp", "fixed")]
        if o is None or f is None:
            rows.append(f"| {e} | – | – | pending |")
            continue
        done += 1
        om, fm = float(np.max(returns(o))), float(np.max(returns(f)))
        win = om > fm
        wins += win
        result = "ORCHID-PID higher" if win else "fixed A2C higher"
        rows.append(f"| {e} | {om:.1f} (median {np.median(returns(o)):.1f}) | {fm:.1f} (median "
                    f"{np.median(returns(f)):.1f}) | {result} |")
    if done < len(PID_ENVS):
        verdict = "supported" if wins >= 2 else "incomplete"
    else:
        verdict = "supported" if wins >= 2 else "not supported"
    out = [f"### 3. ORCHID with PID beats the fixed A2C baseline in 2 of 3 systems: "
           f"{label(mode, verdict)}", "",
           f"Maximum final return over seeds (the paper's \"higher maximum performance\"): "
           f"ORCHID-PID higher in {wins} of {done} systems.", "",
           "| system | ORCHID + PID max | fixed A2C (MLP) max | result |", "|---|---|---|---|",
           *rows, ""]
    if done == len(PID_ENVS) and wins < 2:
        out += ["Diagnosis: the fixed A2C (MLP) baseline reaches a higher maximum than ORCHID's "
                "PID in most systems; a 3-gain PID per action has far less capacity than the "
                "3x64 MLP, and unless ORCHID's design change makes the plant PID-controllable "
                "better than the MLP can control the default plant, the MLP wins (see claim 4 "
                "and fig3 for how far the designs moved).", ""]
    return out


def claim4(results):
    cells = [Cell("balancer", c, "orchid") for c in ("pid", "mlp")]
    mode, got = pick(results, cells)
    rows, verdicts, heavier_all, shorter_all, longer_all = [], [], [], [], True
    from orchid_jax.envs import make

    space = make("balancer").design_space
    d0 = dict(zip(space.names, space.default))
    for c in ("pid", "mlp"):
        s = got[Cell("balancer", c, "orchid")]
        if s is None:
            rows.append(f"| {c} | pending | | |")
            continue
        d_len, d_mass, cols = _balancer_move(s, space)
        shorter, heavier = d_len < 0, d_mass > 0
        ok = shorter and heavier
        longer_all = longer_all and d_len > 0
        verdicts.append(ok)
        heavier_all.append(heavier)
        shorter_all.append(shorter)
        rows.append(f"| {c} | {cols} | {'holds' if ok else 'fails'} |")
    if len(verdicts) < 2:
        verdict = "incomplete"
    else:
        verdict = "supported" if all(verdicts) else (
            "partly supported" if any(verdicts) else "not supported")
    out = [f"### 4. The balancer's design moves toward a shorter upright and a heavier chassis: "
           f"{label(mode, verdict)}", "",
           f"Median final ORCHID design over seeds vs the default (upright "
           f"{100 * d0['upright_length']:.0f} cm, chassis {1000 * d0['chassis_mass']:.0f} g); "
           "paper: 17 cm, 404 g.", "",
           "| controller | upright length | chassis mass | verdict |", "|---|---|---|---|",
           *rows, ""]
    truth = _balancer_truth(results)
    truth_longer = bool(truth) and all(t["upright_length"] > 0 for t in truth.values())
    if truth:
        out += ["The true design gradient at the default design (finite differences, "
                "results/gradient_check.md; return per unit): " + "; ".join(
                    f"{who}: {t['upright_length']:+.3g} per m of upright, "
                    f"{t['chassis_mass']:+.3g} per kg of chassis" for who, t in truth.items())
                + ". Positive means more scores higher on this model.", ""]
    if verdicts and not all(verdicts):
        notes = []
        if truth and not all(heavier_all) and all(t["chassis_mass"] > 0 for t in truth.values()):
            notes.append("the chassis did not get heavier although a heavier chassis is "
                         "uphill here (above): the estimator did not find that direction "
                         "(results/gradient_check.md: the paper's estimator is 1e-3 of the "
                         "truth for an untrained policy and undetermined for a trained one)")
        elif not all(heavier_all):
            notes.append("the chassis did not get heavier. In this model the chassis box is "
                         "centred on the axle, so its mass adds to the translating mass but "
                         "neither a gravity torque nor much pitch inertia; on the real robot "
                         "the chassis' centre of mass presumably sits below the axle, where "
                         "extra mass steadies the upright. A heavier chassis has less to offer "
                         "here, so a weak design gradient need not point that way")
        if not all(shorter_all):
            if truth_longer:
                notes.append("the upright did not get shorter, and at the default design a "
                             "shorter upright is not uphill on this model: the true gradient "
                             "(above) favours a longer, slower-falling one"
                             + (", and the paper's estimator lengthened it" if longer_all
                                else ""))
            else:
                notes.append("the upright did not get shorter: ORCHID's design gradient did "
                             "not favour the faster-falling short pendulum over the longer, "
                             "slower one")
        if mode == "quick":
            notes.append("quick mode: 16 updates cannot move the design far in any direction")
        out += ["Likely causes (hypotheses, from the numbers above): " + "; ".join(notes) + ".",
                ""]
    return out + _balancer_other_estimators(results, mode, space, truth_longer)


def _balancer_move(s, space):
    """(sign of the median upright length's change, sign of the median chassis mass's change,
    the table's two cells) of a cell, changes from the default design."""
    d0 = dict(zip(space.names, space.default))
    L = np.array([d["upright_length"] for d in s["design"]])
    M = np.array([d["chassis_mass"] for d in s["design"]])
    cols = (f"{100 * np.median(L):.1f} cm ({int((L < d0['upright_length']).sum())}/{L.size} "
            f"seeds shorter) | {1000 * np.median(M):.0f} g "
            f"({int((M > d0['chassis_mass']).sum())}/{M.size} seeds heavier)")
    return (int(np.sign(np.median(L) - d0["upright_length"])),
            int(np.sign(np.median(M) - d0["chassis_mass"])), cols)


def _balancer_other_estimators(results, mode, space, truth_longer: bool) -> list:
    """The balancer's design under the ablation's other estimators (MLP), beside the claim:
    not the paper's method, so not part of the verdict."""
    rows, paper_way = [], []
    m_hi = dict(zip(space.names, space.upper))["chassis_mass"]
    others = [(v, Cell("balancer", "mlp", "orchid", v)) for v in ("analytic", "complete",
                                                                  "hybrid")]
    others += [(f"recommended ({c})", Cell("balancer", c, "recommended")) for c in ("mlp", "pid")]
    for variant, cell in others:
        s = common.load_cell(results, mode, cell)
        if s is None:
            continue
        d_len, d_mass, cols = _balancer_move(s, space)
        at_bound = sum(d["chassis_mass"] >= 0.99 * m_hi for d in s["design"])
        rows.append(f"| {variant} | {cols} | {at_bound}/{len(s['design'])} | "
                    f"{np.median(returns(s)):.1f} |")
        if d_len < 0 and d_mass > 0:
            paper_way.append(variant)
    if not rows:
        return []
    out = ["With the ablation's other design estimators (MLP controller, "
           "`results/ablation.md`) and the library's defaults (`recommended`, both controllers); "
           "not the paper's method, so not part of the verdict:", "",
           "| estimator / method | upright length | chassis mass | chassis at its upper bound "
           f"({1000 * m_hi:.0f} g) | median final return |", "|---|---|---|---|---|", *rows, ""]
    if paper_way:
        local = (", although the true gradient at the default design favours a longer upright "
                 "(above): the direction is not the same along the path, and the estimator "
                 "decides whether the design gets there" if truth_longer else "")
        out += [f"With {', '.join(paper_way)} the median design does move the paper's way "
                f"(shorter upright, heavier chassis){local}.", ""]
    return out


def estimators(results):
    """Beside the claims: the ablation (results/ablation.md) in one table of medians, and
    what it says about the estimator and the critic's design conditioning."""
    from ablation import ROWS, cells_for

    cells = cells_for(common.ENVS)
    mode, got = pick(results, cells)
    if all(v is None for v in got.values()):
        return []
    names = ["orchid, critic without v" if v == "nocritic" else v or m for m, v, _, _ in ROWS]
    out = ["## Beside the claims: estimators and the critic's design conditioning", "",
           f"{'Full' if mode == 'full' else 'QUICK'} mode, MLP controller "
           "(`results/ablation.md` has the spread and the designs): median final return over "
           "seeds (in brackets: seeds whose final return reached the solved threshold).", "",
           "| system | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    med, cond_helped, analytic_beats = {}, [], []
    for env in common.ENVS:
        row = []
        for m, v, _, _ in ROWS:
            s = got[Cell(env, "mlp", m, v)]
            if s is None:
                row.append("pending")
                continue
            r = returns(s)
            med[(env, v or m)] = float(np.median(r))
            row.append(f"{np.median(r):.1f} ({int((r >= s['solved_threshold']).sum())}/{r.size})")
        out.append(f"| {env} | " + " | ".join(row) + " |")
        if (env, "orchid") in med and (env, "nocritic") in med:
            cond_helped.append((env, med[(env, "orchid")] > med[(env, "nocritic")]))
        if (env, "orchid") in med and (env, "analytic") in med:
            analytic_beats.append((env, med[(env, "analytic")] > med[(env, "orchid")]))
    out.append("")

    def which(pairs, a, b):
        yes = [e for e, h in pairs if h]
        return f"{len(yes)} of {len(pairs)} systems" + (" (" + ", ".join(
            f"{e} {med[(e, a)]:.3g} vs {med[(e, b)]:.3g}" for e in yes) + ")" if yes else "")

    if cond_helped:
        out.append("- A critic that sees the design gave the paper's estimator the higher median "
                   f"in {which(cond_helped, 'orchid', 'nocritic')}.")
    if analytic_beats:
        out.append("- The analytic estimator's median beat the paper's in "
                   f"{which(analytic_beats, 'analytic', 'orchid')}.")
    for env in common.ENVS:
        scored = {k[1]: x for k, x in med.items() if k[0] == env}
        if len(scored) == len(ROWS):
            best = max(scored, key=scored.get)
            out.append(f"- {env}: highest median with `{best}` ({scored[best]:.1f}).")
    return out + [""]


BASELINES = ("fixed", "cmaes", "random")
#: the goal for the library's defaults: at most this fraction of a search baseline's env steps
STEP_FRACTION = 1 / 3
#: below this probability that a recommended seed beats a seed of the best baseline, a
#: highest median is reported as a close call
CLOSE = 0.75


def recommended(results):  # noqa: C901 (two tables, one verdict per goal)
    """The library's defaults (``recommended``) against fixed, CMA-ES and random search: median
    final return with the per-seed spread, and time to solved (wall s and env steps) against
    the two searches, with the three goals (highest median, solved, <= 1/3 of the steps)."""
    groups = [(e, c) for e in common.ENVS for c in common.controllers(e)]
    methods = ("recommended", *BASELINES, "orchid")
    cells = [Cell(e, c, m) for e, c in groups for m in methods]
    mode, got = pick(results, cells)
    ret_rows, time_rows, notes, close = [], [], [], []
    best = solved = fewer = done = 0
    for e, c in groups:
        cs = {m: got[Cell(e, c, m)] for m in methods}
        if any(cs[m] is None for m in ("recommended", *BASELINES)):
            ret_rows.append(f"| {e} | {c} | pending |" + " |" * 5)
            time_rows.append(f"| {e} | {c} | pending | | | | |")
            continue
        done += 1
        r = {m: returns(s) for m, s in cs.items() if s is not None}
        med = {m: float(np.median(x)) for m, x in r.items()}
        thr = cs["recommended"]["solved_threshold"]

        def spread(m):
            if m not in r:
                return "pending"
            q = np.percentile(r[m], [0, 25, 75, 100])
            return (f"{med[m]:.1f} [{q[1]:.1f}–{q[2]:.1f}; {q[0]:.1f}–{q[3]:.1f}] "
                    f"({int((r[m] >= thr).sum())}/{r[m].size})")

        top = all(med["recommended"] > med[m] for m in BASELINES)
        rival = max(BASELINES, key=med.get)
        margin = med["recommended"] - med[rival]
        x, y = r["recommended"][:, None], r[rival][None, :]
        p_beat = float(np.mean((x > y) + 0.5 * (x == y)))   # a seed beats a rival's seed
        if top and p_beat < CLOSE:
            close.append(f"{e}/{c} ({margin:+.1f} over {rival}, P = {p_beat:.2f})")
        ok_solved = med["recommended"] >= thr
        best += top
        solved += ok_solved
        ret_rows.append(f"| {e} | {c} | " + " | ".join(spread(m) for m in methods) +
                        f" | {'yes' if top else 'no'} ({margin:+.1f} vs {rival}; "
                        f"P = {p_beat:.2f}) |")
        conv = {m: convergence(cs[m]) for m in ("recommended", "cmaes", "random")}
        rc = conv["recommended"]
        frac = {m: rc["steps"] / conv[m]["steps"] for m in ("cmaes", "random")}
        converged = 2 * rc["reached"] >= rc["n"]
        ok_steps = converged and all(f <= STEP_FRACTION for f in frac.values())
        fewer += ok_steps
        fmt_c = lambda x: (f"{x['wall']:.1f} s, {x['steps']:.3g} steps "
                           f"({x['reached']}/{x['n']})")
        time_rows.append(f"| {e} | {c} | {fmt_c(rc)} | {fmt_c(conv['cmaes'])} | "
                         f"{fmt_c(conv['random'])} | {frac['cmaes']:.2f} / {frac['random']:.2f}"
                         f" | {'yes' if ok_steps else 'no'} |")
        why = []
        if not top:
            beat = [m for m in BASELINES if med[m] >= med["recommended"]]
            why.append("median " + f"{med['recommended']:.1f} not above " + ", ".join(
                f"{m} {med[m]:.1f}" for m in beat))
        if not ok_solved:
            why.append(f"median final return {med['recommended']:.1f} below the solved "
                       f"threshold {thr:g}")
        if not converged:
            why.append(f"reached the threshold in training in {rc['reached']}/{rc['n']} seeds, "
                       "so its time to solved is mostly the end of its budget")
        elif not ok_steps:
            why.append("needed " + " and ".join(f"{frac[m]:.2f}x {m}'s env steps"
                                                for m in ("cmaes", "random")))
        if why:
            shift, names = design_shift(cs["recommended"])
            why.append("its design moved a median " + ", ".join(
                f"{x:.0f} % of the {n} range" for x, n in zip(shift, names)))
            notes.append(f"{e}/{c}: " + "; ".join(why))
    n = len(groups)
    goal = lambda k: "met" if k == n else (f"{k} of {done}" + (f" ({n - done} pending)"
                                                                if done < n else ""))
    verdict = "all three goals met" if best == solved == fewer == n else "goals not all met"
    out = ["### 5. The library's recommended defaults against fixed, CMA-ES and random search: "
           f"{label(mode, verdict)}",
           "", "`recommended` is `python -m orchid_jax.train --env E --controller C` with no "
           "method or estimator flag (the library's tuned defaults), the same budget B and seeds "
           "as fixed and ORCHID, i.e. a quarter of a search baseline's env steps. Goals: the "
           "highest median final return in every group (strictly above fixed, CMA-ES and random "
           f"search): **{goal(best)}**; a median final return at the solved threshold: "
           f"**{goal(solved)}**; solved in training (at least half of the seeds) with at most "
           f"a third of CMA-ES's and random search's env steps: **{goal(fewer)}**.", "",
           "Final return: median [q25–q75; min–max] over seeds (seeds at or above the solved "
           "threshold). Last column: the margin over the best baseline's median, and P, the "
           "probability that a recommended seed's return beats one of that baseline's seeds "
           "(all 10 x 10 pairs, ties half).", "",
           "| system | controller | " + " | ".join(methods) + " | highest median |",
           "|---" * (len(methods) + 3) + "|", *ret_rows, "",
           "Time to solved (Table I's definition: mean over seeds of the wall seconds and env "
           "steps to the solved threshold in training, the end of the budget for seeds that "
           "never reach it; reached/seeds in brackets):", "",
           "| system | controller | recommended | CMA-ES | random | recommended's env steps / "
           "CMA-ES's / random's | <= 1/3 and solved |", "|---|---|---|---|---|---|---|",
           *time_rows, ""]
    if close:
        out += [f"Close calls (P < {CLOSE:g}: another 10 seeds could reorder the medians): "
                + "; ".join(close) + ".", ""]
    if notes:
        out += ["Where it falls short, from the numbers:", ""] + [f"- {x}." for x in notes] + [""]
    return out


def _balancer_truth(results) -> dict:
    """The finite-difference design gradient of the balancer at its default design, per
    policy, from the design-gradient check's cache (empty when it has not been run)."""
    import json

    out = {}
    for kind, who in (("trained", "default run's policy"), ("untrained", "untrained policy")):
        path = pathlib.Path(results) / "raw" / "gradcheck" / f"balancer-{kind}-default.json"
        try:
            r = json.loads(path.read_text())
            g = r["per_window"][0]["truth"]["gradient"]
            out[who] = dict(zip(r["design"], g))
        except (OSError, ValueError, KeyError, IndexError):
            continue
    return out


def build(results: pathlib.Path) -> str:
    parts = [START, "## Claims (computed by `experiments/claims.py` from the results files)", "",
             f"Generated {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}. "
             "Each verdict uses the full-mode cells as soon as any of a claim's cells exists in "
             "full mode (the rest are pending), else the quick-mode ones (labelled). Do not edit "
             "this section by hand; "
             "rerun `python experiments/claims.py`.", ""]
    for fn in (claim1, claim2, claim3, claim4, recommended, estimators):
        parts += fn(results)
    parts.append(END)
    return "\n".join(parts)


def write(results: pathlib.Path) -> pathlib.Path:
    path = results / "README.md"
    section = build(results)
    text = path.read_text() if path.exists() else "# Results\n\n"
    if START in text and END in text:
        a, b = text.index(START), text.index(END) + len(END)
        text = text[:a] + section + text[b:]
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    common.write_text(path, text)
    return path


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results-dir", default=str(common.RESULTS))
    args = p.parse_args()
    path = write(pathlib.Path(args.results_dir))
    print(f"wrote the claims section of {path}")


if __name__ == "__main__":
    main()
