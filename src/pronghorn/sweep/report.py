"""``summary.md`` and the plots of a sweep, from its table's rows (nothing typed by hand).

The success rate of each variant (grid point) with its 95 % Wilson score interval, the success
rate against each swept parameter (per grid value; random parameters in quantile bins), every
failed run with its reason, and the distributions of the main metrics.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

__all__ = ["main_metrics", "overheads", "wilson", "write_plots", "write_summary"]

Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (``(0, 1)`` for no trials)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # at 0 or n successes the bound is 0 or 1 exactly (rounding left 1 - 1e-16 at n: below p itself,
    # which matplotlib's error bars refused, and the sweep's plots were lost)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def main_metrics(rows: list[dict], wanted: list[str] | None = None, n: int = 6) -> list[str]:
    """The metric columns to plot: ``wanted`` (without ``m.``), else the first ``n`` that vary."""
    if wanted:
        return [f"m.{w}" for w in wanted if any(f"m.{w}" in r for r in rows)]
    out = []
    for c in dict.fromkeys(c for r in rows for c in r if c.startswith("m.")):
        vals = _numbers(rows, c)
        if len(vals) >= 2 and np.ptp(vals) > 0:
            out.append(c)
        if len(out) == n:
            break
    return out


def _numbers(rows: list[dict], column: str) -> np.ndarray:
    vals = [r.get(column) for r in rows]
    return np.array(
        [
            float(v)
            for v in vals
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        ]
    )


def _swept(rows: list[dict], keys: list[str]) -> list[tuple[str, list[tuple[str, list[dict]]]]]:
    """For each swept key: its groups of rows, (label, rows), per value or per quantile bin."""
    out = []
    for key in keys:
        col = f"p.{key}"
        values = [r.get(col) for r in rows]
        distinct = sorted({v for v in values if v is not None}, key=lambda v: (str(type(v)), v))
        numeric = all(isinstance(v, int | float) for v in distinct)
        if len(distinct) <= 8 or not numeric:
            groups = [(str(v), [r for r in rows if r.get(col) == v]) for v in distinct]
        else:
            edges = np.quantile(np.array(distinct, dtype=float), np.linspace(0, 1, 6))
            groups = []
            for i in range(5):
                lo, hi = edges[i], edges[i + 1]
                last = i == 4
                g = [r for r in rows if r.get(col) is not None and lo <= r[col] and (r[col] < hi or last)]
                groups.append((f"[{lo:.4g}, {hi:.4g}{']' if last else ')'}", g))
        out.append((key, groups))
    return out


def _rate_line(label: str, group: list[dict]) -> str:
    n = len(group)
    k = sum(1 for r in group if r.get("success"))
    lo, hi = wilson(k, n)
    return f"| {label} | {n} | {k} | {100 * k / max(n, 1):.1f} % | {100 * lo:.1f}–{100 * hi:.1f} % |"


def write_summary(out_dir: Path, rows: list[dict], meta: dict) -> Path:
    """``DIR/summary.md``: the success rates with 95 % Wilson intervals, and the failed runs.

    Per variant and per swept parameter; the failed runs with their reasons; the sweep's own
    figures (workers, Ray's overhead).
    """
    lines = [f"# Sweep: {meta.get('scenario', '?')} ({meta.get('robot', '?')})", ""]
    lines += [f"`{meta['command']}`", ""] if meta.get("command") else []
    k = sum(1 for r in rows if r.get("success"))
    lo, hi = wilson(k, len(rows))
    if meta.get("runs") and len(rows) < meta["runs"]:
        lines += [
            f"**Partial: {len(rows)} of the sweep's {meta['runs']} runs are in the table** "
            "(rerun the command to run the rest).",
            "",
        ]
    lines += [
        f"**{k}/{len(rows)} succeeded ({100 * k / max(len(rows), 1):.1f} %, 95 % Wilson interval "
        f"{100 * lo:.1f}–{100 * hi:.1f} %).**",
        "",
    ]
    header = ["| | runs | succeeded | rate | 95 % interval |", "|---|---:|---:|---:|---|"]
    variants = defaultdict(list)
    for r in rows:
        variants[r.get("variant") or "(all)"].append(r)
    if len(variants) > 1:
        lines += ["## Per variant", "", *header]
        lines += [_rate_line(v, g) for v, g in variants.items()]
        lines.append("")
    for key, groups in _swept(rows, meta.get("random_keys", [])):
        lines += [f"## Against `{key}` (drawn: {meta.get('random', {}).get(key, '')})", "", *header]
        lines += [_rate_line(label, g) for label, g in groups]
        lines.append("")
    failed = [r for r in rows if not r.get("success")]
    lines += ["## Failed runs", ""]
    if failed:
        shown = failed[:50]
        keys = sorted({c for r in shown for c in r if c.startswith("p.")} - set(meta.get("fixed_keys", [])))
        lines += ["| run | seed | " + " | ".join(k[2:] for k in keys) + " | why |"]
        lines += ["|---|---:|" + "---:|" * len(keys) + "---|"]
        for r in shown:
            vals = " | ".join(_fmt(r.get(c)) for c in keys)
            lines.append(
                f"| {r['run_id']} | {r['seed']} | {vals} | {str(r.get('failure', '')).replace('|', '/')} |"
            )
        if len(failed) > len(shown):
            lines.append(f"\n… and {len(failed) - len(shown)} more (the table has them all).")
    else:
        lines.append("None.")
    lines.append("")
    lines += _figures(rows, meta)
    path = Path(out_dir) / "summary.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def overheads(rows: list[dict]) -> np.ndarray:
    """Ray's overhead per run: its task's submission to its result, less the run's own time."""
    return np.array(
        [
            max(0.0, r["latency_s"] - r["wall_s"])
            for r in rows
            if r.get("latency_s") is not None and r.get("wall_s")
        ]
    )


def _figures(rows: list[dict], meta: dict) -> list[str]:
    walls = _numbers(rows, "wall_s")
    over = overheads(rows)
    lines = ["## The sweep", ""]
    if len(walls):
        lines.append(f"- Runs' wall time: median {np.median(walls):.1f} s, max {np.max(walls):.1f} s.")
    if len(over):
        lines.append(
            f"- Ray's overhead per run (a task's submission to its result, less the run's own time; "
            f"{len(over)} runs): mean {np.mean(over):.3f} s, max {np.max(over):.3f} s."
        )
    codes = sorted({str(r.get("code")) for r in rows if r.get("code")})
    if codes:
        lines.append(f"- Code: {', '.join(codes)}.")
    return lines + [""]


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_plots(out_dir: Path, rows: list[dict], swept: list[str], metrics: list[str]) -> list[Path]:
    """``success_vs_KEY.png`` per swept parameter, ``metrics.png`` (histograms of ``metrics``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for key, groups in _swept(rows, swept):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        xs = np.arange(len(groups))
        rates = [sum(1 for r in g if r.get("success")) / max(len(g), 1) for _, g in groups]
        ci = [wilson(sum(1 for r in g if r.get("success")), len(g)) for _, g in groups]
        err = np.array(
            [
                [r - c[0] for r, c in zip(rates, ci, strict=True)],
                [c[1] - r for r, c in zip(rates, ci, strict=True)],
            ]
        )
        ax.bar(xs, rates, color="#4c72b0", alpha=0.8)
        ax.errorbar(xs, rates, yerr=err, fmt="none", ecolor="k", capsize=4, label="95 % Wilson")
        ax.set_xticks(xs, [label for label, _ in groups], rotation=20, fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("success rate")
        ax.set_xlabel(key)
        ax.legend(loc="lower left", fontsize=8)
        fig.tight_layout()
        path = Path(out_dir) / f"success_vs_{key.replace('.', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    if metrics:
        cols = min(3, len(metrics))
        nrows = math.ceil(len(metrics) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4 * cols, 2.8 * nrows), squeeze=False)
        for ax, m in zip(axes.flat, metrics, strict=False):
            ok = _numbers([r for r in rows if r.get("success")], m)
            bad = _numbers([r for r in rows if not r.get("success")], m)
            bins = np.histogram_bin_edges(np.concatenate([ok, bad]) if len(ok) + len(bad) else [0, 1], 20)
            ax.hist(
                [ok, bad],
                bins=bins,
                stacked=True,
                color=["#4c72b0", "#c44e52"],
                label=["succeeded", "failed"],
            )
            ax.set_title(m[2:], fontsize=9)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=8)
        fig.tight_layout()
        path = Path(out_dir) / "metrics.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
