"""The design-gradient check's result as a terminal table and as Markdown."""

from __future__ import annotations

from typing import Optional

import numpy as np

__all__ = ["format_table", "format_markdown"]


def _vec(x, se=None):
    x = np.atleast_1d(np.asarray(x, np.float64))
    if se is None:
        return "[" + ", ".join(f"{v:+.3g}" for v in x) + "]"
    se = np.atleast_1d(np.asarray(se, np.float64))
    return "[" + ", ".join(f"{v:+.3g}±{s:.2g}" for v, s in zip(x, se)) + "]"


def _f(x, fmt="+.2f"):
    return "n/a" if x is None or not np.isfinite(x) else format(x, fmt)


def _header_lines(result) -> list[str]:
    design = ", ".join(f"{n}={v:.4g} {result['design_units'][n]}"
                       for n, v in result["design"].items())
    return [f"{result['env']} at {design}; policy: {result['policy']}; critic: "
            f"{result['critic']}; horizon {result['horizon']} of {result['episode_length']} "
            f"steps; gamma {result['gamma']:g}; {result['episodes']} episodes per K; "
            f"seed {result['seed']}"
            + (f"; contacts {result['backward_softening']:g}x softer in the backward pass"
               if result.get("backward_softening", 1.0) != 1.0 else "")
            + (f"; each episode's window gradient clipped to the batch's "
               f"{100 * result['clip_quantile']:g}th-percentile norm"
               if result.get("clip_quantile") is not None else "")]


def _truth_line(pk, names) -> str:
    t = pk["truth"]
    steps = "/".join(f"{100 * f:g}%" for f in t["fractions"])
    diffs = ", ".join(f"{100 * b['fraction']:g}%: {100 * b['relative_difference']:.0f}%"
                      for b in t["by_step"] if b["relative_difference"])
    return (f"K={pk['window']}: truth dJ/d({', '.join(names)}) = "
            f"{_vec(t['gradient'], t['gradient_se'])} (h = {steps} of range, reference "
            f"{100 * t['fractions'][t['reference']]:g}%; differences {diffs or 'none'}; "
            f"{'stable' if t['stable'] else 'UNSTABLE'}); mean return "
            f"{pk['mean_return']:.4g} ± {pk['mean_return_se']:.2g}")


def format_table(result: dict) -> str:
    """The check as plain text: the truth per K, then estimator x K rows."""
    names = list(result["design"])
    pct = f"{100 * result['confidence']:g}%"
    lines = _header_lines(result)
    lines += [_truth_line(pk, names) for pk in result["per_window"]]
    head = ["estimator", "K", "cosine", f"{pct} interval", "P(uphill)", "norm ratio",
            f"{pct} interval", "|z| vs truth", "gradient ± se"]
    rows = [[r["estimator"], str(r["window"]), _f(r["cosine"]),
             f"[{_f(r['cosine_interval'][0])}, {_f(r['cosine_interval'][1])}]",
             _f(r["uphill_fraction"], ".2f"), _f(r["norm_ratio"], ".3g"),
             f"[{_f(r['norm_ratio_interval'][0], '.3g')}, "
             f"{_f(r['norm_ratio_interval'][1], '.3g')}]", _f(r["max_abs_z"], ".1f"),
             _vec(r["gradient"], r["gradient_se"])] for r in result["rows"]]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    lines.append("-" * len(lines[-1]))
    lines += ["  ".join(x.ljust(w) for x, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def format_markdown(result: dict, title: Optional[str] = None) -> str:
    """The check as a markdown section (header, truth per K, table)."""
    names = list(result["design"])
    pct = f"{100 * result['confidence']:g}%"
    out = [f"### {title or 'Design-gradient check: ' + result['env']}", ""]
    out += [f"{line}" for line in _header_lines(result)]
    out.append("")
    out += [f"- {_truth_line(pk, names)}" for pk in result["per_window"]]
    out += ["", f"| estimator | K | cosine | {pct} interval | P(uphill) | norm ratio | "
                f"{pct} interval | \\|z\\| vs truth | gradient ± se ({', '.join(names)}) |",
            "|---|---:|---:|---|---:|---:|---|---:|---|"]
    for r in result["rows"]:
        out.append(f"| {r['estimator']} | {r['window']} | {_f(r['cosine'])} | "
                   f"[{_f(r['cosine_interval'][0])}, {_f(r['cosine_interval'][1])}] | "
                   f"{_f(r['uphill_fraction'], '.2f')} | {_f(r['norm_ratio'], '.3g')} | [{_f(r['norm_ratio_interval'][0], '.3g')}, "
                   f"{_f(r['norm_ratio_interval'][1], '.3g')}] | {_f(r['max_abs_z'], '.1f')} | "
                   f"{_vec(r['gradient'], r['gradient_se'])} |")
    return "\n".join(out) + "\n"
