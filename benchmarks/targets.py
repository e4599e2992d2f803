"""The engine's speed targets, measured as a user runs the engine: whole commands, repeated.

    python benchmarks/targets.py [--repeat 5] [--only NAME ...] [--n 100] [--out FILE.md]

Each target is one ``python -m netmodel run`` of the default scene (lambda 0.1, seed 0) at
n x n pores with n boundary-layer rows, start-up included, with a wall-time limit:

==============  ===================================================  ========
name            scene                                                limit
==============  ===================================================  ========
rigid_bt        rigid, to breakthrough                               2.5 s
rigid_s005      rigid, to S = 0.05                                   10 s
paper_bt        ``paper`` (exact vapour), to breakthrough            20 s
paper_tol_bt    ``paper``, vapour.radius_tolerance = 3e-3, to BT     6 s
==============  ===================================================  ========

The limits are those of the engine-speed work for 100 x 100 on this 2-core machine; at
another ``--n`` the table is printed without verdicts. The repeats go round the targets in
turn (one run of each, then the next round), so that the machine's drift, which moves
absolute times by 10-20 % within minutes here, reaches every target alike. Printed per
target: the events, the median wall time with its range, the median CPU time and peak RSS
of the process, and the verdict: "met" when the slowest run is within the limit, "met at
the median" when only the median is, else "not met" with the factor by which the median is
above the limit. ``--out`` also writes the table as Markdown. Run it with nothing else on
the machine: a second job on the other core slows these runs by tens of percent.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from dataclasses import dataclass

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scaling import run  # noqa: E402  (a sibling script)


@dataclass(frozen=True)
class Target:
    name: str
    label: str
    model: str
    settings: tuple[str, ...]
    limit_s: float  #: wall-time limit at 100 x 100, s


BREAKTHROUGH = ("stop.at=breakthrough",)
TARGETS = (
    Target("rigid_bt", "rigid, to breakthrough", "rigid", BREAKTHROUGH, 2.5),
    Target("rigid_s005", "rigid, to S = 0.05", "rigid",
           ("stop.at=saturation", "stop.saturation=0.05"), 10.0),
    Target("paper_bt", "paper (exact), to breakthrough", "paper", BREAKTHROUGH, 20.0),
    Target("paper_tol_bt", "paper, radius_tolerance 3e-3, to breakthrough", "paper",
           BREAKTHROUGH + ("vapour.radius_tolerance=3e-3",), 6.0),
)
#: the lattice the limits are set for
LIMIT_N = 100


def verdict(walls: list[float], limit_s: float) -> str:
    """'met' (every run within ``limit_s``), 'met at the median', or 'not met (x F)' with
    F = median / limit."""
    median = statistics.median(walls)
    if max(walls) <= limit_s:
        return "met"
    if median <= limit_s:
        return "met at the median"
    return f"not met (x {median / limit_s:.2f})"


def measure(targets, n: int, repeat: int) -> dict[str, dict]:
    """Run every target ``repeat`` times, round by round; per target name: its walls, CPU
    times (s), peak RSS (MB) and events."""
    import netmodel

    found = {t.name: {"wall": [], "cpu": [], "rss": [], "events": None} for t in targets}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(repeat):
            for t in targets:
                out = os.path.join(tmp, f"{t.name}.h5")
                wall, cpu, rss = run(n, t.model, out, *t.settings)
                rec = found[t.name]
                rec["wall"].append(wall)
                rec["cpu"].append(cpu)
                rec["rss"].append(rss)
                rec["events"] = netmodel.load(out).events
                print(f"round {round_ + 1}/{repeat}: {t.name} {wall:.2f} s", file=sys.stderr)
    return found


def table(targets, found: dict[str, dict], n: int) -> list[str]:
    """The result as Markdown table rows (header included)."""
    rows = [f"| target ({n} x {n} + {n} BL rows, whole command) | events | wall time, median "
            "(range) | CPU, median | peak RSS | limit | verdict |",
            "|---|---|---|---|---|---|---|"]
    for t in targets:
        rec = found[t.name]
        walls = rec["wall"]
        limit = f"{t.limit_s:g} s" if n == LIMIT_N else "-"
        judged = verdict(walls, t.limit_s) if n == LIMIT_N else "-"
        rows.append(f"| {t.label} | {rec['events']} | {statistics.median(walls):.2f} s "
                    f"({min(walls):.2f}-{max(walls):.2f}) | "
                    f"{statistics.median(rec['cpu']):.2f} s | "
                    f"{statistics.median(rec['rss']):.0f} MB | {limit} | {judged} |")
    return rows


def main(argv=None) -> None:
    names = [t.name for t in TARGETS]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", nargs="+", choices=names, default=names)
    ap.add_argument("--n", type=int, default=LIMIT_N)
    ap.add_argument("--out", default=None, help="also write the table here (Markdown)")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.n < 2:
        ap.error("--repeat must be >= 1 and --n >= 2")
    targets = [t for t in TARGETS if t.name in args.only]
    rows = table(targets, measure(targets, args.n, args.repeat), args.n)
    text = "\n".join(rows) + f"\n\n({args.repeat} runs each, round by round.)\n"
    print(text, end="")
    if args.out:
        from netmodel.results import atomic_text

        atomic_text(args.out, text)


if __name__ == "__main__":
    main()
