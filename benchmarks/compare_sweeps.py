"""Paired differences between two ensembles of one grid: an approximation against its reference.

    python benchmarks/compare_sweeps.py REFERENCE APPROXIMATION [--out FILE.md]

REFERENCE and APPROXIMATION are sweep folders (or their ``summary.csv`` files) whose runs
share names: the same grid points and seeds, e.g. the folders of ``sweeps/paper.toml`` and
``sweeps/paper_tolerance.toml``, which differ only in ``vapour.radius_tolerance``. A folder
whose sweep has not finished counts the result files it holds (its tables are rebuilt from
them first, as ``netmodel sweep --resume`` would).

For each grid point, over the seeds complete in both: per quantity (S_BT, t~_BT, e~_BT,
t~ at the end of the run) the mean paired difference, approximation minus reference, with
its standard error, and the largest |difference|; the larger of the two ensembles' flagged
shares (per run the larger of its share of events with a particle moved more than 0.5 R and
its share with an open contact, averaged over the point's runs: at least the share of
events with either flag); and the two summed wall times with their ratio. The
wall times are the result files' own clocks, so the ratio also holds whatever else differed
between the two sweeps (code version, machine load): say so where it is quoted.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

QUANTITIES = (("S_BT", "S_BT"), ("t_BT", "t~_BT"), ("e_BT", "e~_BT"), ("t_end", "t~_end"))


def read_runs(source: str) -> dict[str, dict]:
    """Run name -> summary row, from a sweep folder or a summary.csv file."""
    from netmodel.sweep import MANIFEST, read_summary, rebuild_tables

    path = Path(source)
    if path.is_dir() and (path / MANIFEST).exists():
        rebuild_tables(path)
    return {row["run"]: row for row in read_summary(path)}


def point_of(name: str) -> str:
    """The grid point of a run name (the name without its seed)."""
    return "__".join(p for p in name.split("__") if not p.startswith("seed="))


def _flagged(runs: list[dict]) -> float:
    """The mean over ``runs`` of each run's larger flagged share (summary.csv keeps the
    share of events with a particle past 0.5 R and that with an open contact apart, so
    this is at least, not exactly, the share of events with either flag)."""
    return sum(max(r["large_displacement_share"], r["open_contact_share"])
               for r in runs) / len(runs)


def compare(reference: dict[str, dict], approximation: dict[str, dict]) -> list[dict]:
    """Per grid point (in the reference's order): pairs, per quantity (mean, sem, max |d|),
    flagged share, the two wall-time sums."""
    from netmodel.sweep import mean_sem

    points: dict[str, list[tuple[dict, dict]]] = {}
    for name, ref in reference.items():
        other = approximation.get(name)
        points.setdefault(point_of(name), [])
        if other is not None and ref.get("complete") is True and other.get("complete") is True:
            points[point_of(name)].append((ref, other))
    rows = []
    for point, pairs in points.items():
        row = {"point": point, "pairs": len(pairs)}
        for key, _ in QUANTITIES:
            diffs = [b[key] - a[key] for a, b in pairs]
            finite = [d for d in diffs if math.isfinite(d)]
            mean, sem, _ = mean_sem(finite)
            row[key] = (mean, sem, max((abs(d) for d in finite), default=math.nan))
        row["flagged"] = max(_flagged([a for a, _ in pairs]),
                             _flagged([b for _, b in pairs])) if pairs else math.nan
        row["wall"] = (sum(a["wall_time_s"] for a, _ in pairs),
                       sum(b["wall_time_s"] for _, b in pairs))
        rows.append(row)
    return rows


def _label(point: str) -> str:
    parts = dict(p.partition("=")[::2] for p in point.split("__"))
    model = parts.pop("mechanics.model", "")
    rest = ", ".join(f"{k.split('.')[-1]} {v}" for k, v in parts.items() if v != "")
    return f"{model}{', ' + rest if rest else ''}"


def markdown(rows: list[dict]) -> str:
    head = ["point", "pairs", *(f"{label}: mean +- SE (max \\|d\\|)" for _, label in QUANTITIES),
            "flagged", "wall time (reference / approximation)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total = [0.0, 0.0]
    for row in rows:
        cells = [_label(row["point"]), str(row["pairs"])]
        for key, _ in QUANTITIES:
            mean, sem, worst = row[key]
            cells.append("-" if not math.isfinite(mean) else
                         f"{mean:+.2e} +- {sem:.1e} ({worst:.1e})" if math.isfinite(sem) else
                         f"{mean:+.2e} ({worst:.1e})")
        cells.append("-" if not math.isfinite(row["flagged"]) else f"{100 * row['flagged']:.0f} %")
        a, b = row["wall"]
        total[0] += a
        total[1] += b
        cells.append(f"{a:.0f} / {b:.0f} s ({b / a:.2f})" if a > 0 else "-")
        lines.append("| " + " | ".join(cells) + " |")
    pairs = sum(r["pairs"] for r in rows)
    if total[0] > 0:
        lines.append(f"\n{pairs} pairs; summed wall time {total[0] / 3600:.2f} h (reference) "
                     f"against {total[1] / 3600:.2f} h (approximation), ratio "
                     f"{total[1] / total[0]:.2f}.")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", help="sweep folder or summary.csv of the reference ensemble")
    ap.add_argument("approximation", help="sweep folder or summary.csv of the other one")
    ap.add_argument("--out", default=None, help="also write the table to this Markdown file")
    args = ap.parse_args(argv)
    try:
        runs = [read_runs(source) for source in (args.reference, args.approximation)]
    except OSError as exc:
        print(f"error: cannot read a summary ({exc})", file=sys.stderr)
        return 2
    text = markdown(compare(*runs))
    sys.stdout.write(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
