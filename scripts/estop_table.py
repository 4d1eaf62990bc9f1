"""The README's E-stop force-feedback table (issue 20), from the runs' table of a results sweep.

Reads ``DIR/runs.parquet`` (``scripts/results.py``'s ``--out-dir``, or a ``pronghorn sweep estop``
output), keeps the ``estop`` rows, groups them by button height (``p.estop.height``; the default
0.40 m where it was not set) and writes one row per height: latched, knee crossings, the stance
the robot chose for the press, peak foot force, the force fed back and eq. 12 against the simulated
force (per sample / of the mean), and the device's force. The table goes between the README's
estop-table markers (``--readme``), with the commit and seeds it came from.

    python scripts/estop_table.py out/results_estop [--readme README.md]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent))
from readme_blocks import between_markers, span  # noqa: E402

MARKERS = ("<!-- estop-table: scripts/estop_table.py writes what follows -->", "<!-- /estop-table -->")


def _default_height() -> float:
    from pronghorn.scenarios.estop import EStop

    return float(EStop().default_params()["estop"]["height"])


def _span(values, scale: float = 1.0, fmt: str = ".1f") -> str:
    """``readme_blocks.span`` at the table's precision (a tenth by default)."""
    return span(values, scale, fmt)


def _seeds(seeds) -> str:
    s = sorted(set(int(x) for x in seeds))
    return f"{s[0]}–{s[-1]}" if s == list(range(s[0], s[-1] + 1)) else ", ".join(map(str, s))


def table(rows: list[dict], source: str) -> str:
    """The table (Markdown, with its source line) of ``rows``' estop runs, a row per button height."""
    runs = [r for r in rows if r.get("scenario") == "estop"]
    if not runs:
        raise SystemExit("no estop runs in the table")
    # one row per height: anything else that varies (another robot, feedback source, ...) would
    # be mixed into it
    for key in sorted(
        {k for r in runs for k in r if k == "robot" or k.startswith("p.")} - {"p.estop.height"}
    ):
        if len({str(r.get(key)) for r in runs}) > 1:
            raise SystemExit(f"the estop runs differ in {key}: one table per setting")
    default = _default_height()
    by_height: dict[float, list[dict]] = {}
    for r in runs:
        h = r.get("p.estop.height")
        by_height.setdefault(round(float(default if h is None else h), 3), []).append(r)
    codes = sorted({str(r.get("code")) for r in runs})
    per_height = {_seeds(r["seed"] for r in g) for g in by_height.values()}
    seeds = per_height.pop() if len(per_height) == 1 else "; ".join(sorted(per_height))
    lines = [
        f"Seeds {seeds} at each height, commit {', '.join(codes)} (the runs in `{source}`); errors "
        "after the feedback's 15 Hz filter, over every sample of the manipulation "
        'whose simulated force is above 5 N; "mean" is the error of the mean force.',
        "",
        "| button height | latched | knee crossings | stance moved: sideways / up | peak foot force "
        "| fed back (observer): per sample / mean | eq. 12: per sample / mean | device force (limit 12 N) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for h in sorted(by_height):
        g = by_height[h]

        def col(key, rows=g):
            return [float(r[f"m.{key}"]) for r in rows if r.get(f"m.{key}") is not None]

        latched = sum(bool(r.get("m.button_pressed")) for r in g)
        crossings = sorted(set(int(x) for x in col("knee_crossings")))
        saturated = sum(col("device_saturated_below_limit_ticks"))
        lines.append(
            f"| {h:.2f} m | {latched}/{len(g)} | {', '.join(map(str, crossings))} "
            f"| {_span(col('press_stance_y_m'), 100, '.0f')} / "
            f"{_span(col('press_stance_z_m'), 100, '.0f')} cm "
            f"| {_span(col('max_foot_force_n'))} N "
            f"| {_span(col('feedback_err_rel'), 100)} % / {_span(col('feedback_err_mean_rel'), 100)} % "
            f"| {_span(col('eq12_err_rel'), 100)} % / {_span(col('eq12_err_mean_rel'), 100)} % "
            f"| {_span(col('max_device_force_n'))} N, "
            + (
                "never saturated |"
                if saturated == 0
                else f"saturated below its range on {saturated:.0f} ticks |"
            )
        )
    return "\n".join(lines)


def into_readme(readme: Path, text: str) -> None:
    """``text`` between the README's estop-table markers (none: an error)."""
    body = between_markers(readme.read_text(), MARKERS, text)
    if body is None:
        raise SystemExit(f"{readme}: no estop-table markers")
    readme.write_text(body)
    print(f"wrote the estop table into {readme}")


def main(argv=None) -> int:
    """Print the table, or write it into ``--readme``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs_dir", type=Path, help="a directory with runs.parquet")
    ap.add_argument("--readme", type=Path, help="write the table between this file's estop-table markers")
    args = ap.parse_args(argv)
    rows = pq.read_table(args.runs_dir / "runs.parquet").to_pylist()
    text = table(rows, str(args.runs_dir))
    if args.readme:
        into_readme(args.readme, text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
