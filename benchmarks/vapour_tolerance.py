"""Error against run time of the ``vapour.radius_tolerance`` approximation (deformable runs).

    python benchmarks/vapour_tolerance.py [--n 60] [--seeds 0 1] [--eps0 0.05]
                                          [--tolerances 0 1e-6 1e-5 1e-4 1e-3 1e-2]
                                          [--saturation S] [--out reports/tolerance]
                                          [--summarise-only]

For each seed, runs ``mechanics.model = "paper"`` (lambda 0.1, n x n pores, n BL rows, to
breakthrough, or with ``--saturation`` on to that S, as the paper sweep's drying curves do;
the breakthrough values are recorded on the way) with the exact vapour path (tolerance 0) and
with each tolerance, in this one process, seed by seed (each seed's exact run right before
its approximate ones, so that a drift of the machine's speed falls on both sides of a
ratio). Per run it compares with the exact run of the same seed: the differences of S_BT,
t~_BT and e~_BT, the share of events whose invaded pore differs from the exact sequence
(position by position, up to the shorter one), the wall time over the exact run's, the
factorisations per event, and the share of events the model flags (a particle moved
> 0.5 R, or an open contact).

Writes into ``--out`` (unless it is ``-``): ``tolerance.csv`` (one row per run, appended
as each seed finishes), ``tolerance.md`` (per tolerance: the largest difference over the
seeds, the time ratio of the seeds' summed wall times) and ``tolerance.png`` (each error
against the time ratio, per seed and over the seeds). ``--summarise-only`` rebuilds the
table and the figure from an existing ``tolerance.csv``.

Run as a script, it pins OpenBLAS / OpenMP / MKL to one thread (it re-executes itself with
those thread counts at 1), as a sweep runs each of its runs
(:func:`netmodel.sweep.run_environment`): the low-rank update's dense products would
otherwise take the second core, which the exact path's factorisations do not use, and
the ratio would not be what an ensemble on every core gets.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path

_THREADS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
if __name__ == "__main__" and any(os.environ.get(v) != "1" for v in _THREADS):
    os.environ.update({v: "1" for v in _THREADS})  # before numpy loads a BLAS
    os.execv(sys.executable, [sys.executable, *sys.argv])

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from drying_budget import compare, run, write_rows  # noqa: E402  (the same run and rule)

#: the errors the table and the figure report: csv key, table head, axis label, and the
#: level at which the figure draws values below it (log axes; an exact match is 0)
ERRORS = (("dS_BT", "\\|dS_BT\\|", r"$|\Delta S_{BT}|$", 1e-14),
          ("dt_BT", "\\|dt~_BT\\|", r"$|\Delta \tilde t_{BT}|$", 1e-14),
          ("de_BT", "\\|de~_BT\\|", r"$|\Delta \tilde e_{BT}|$", 1e-14),
          ("sequence_differs", "invaded pores that differ", "invasion positions\nthat differ",
           1e-5))


def measure(args, seed: int) -> list[dict]:
    """The exact run of ``seed`` and each tolerance's run against it."""
    stop = {} if args.saturation is None else {"stop__at": "saturation",
                                               "stop__saturation": args.saturation}
    rows, exact = [], None
    for tol in [0.0] + [t for t in args.tolerances if t != 0.0]:
        res = run(args.n, 0.1, args.eps0, seed, {"mechanics__model": "paper",
                                                  "vapour__radius_tolerance": tol, **stop})
        if exact is None:
            exact = res
        rows.append({"n": args.n, "eps0": args.eps0, "seed": seed, "tolerance": tol,
                     "wall_s": res["wall_s"], "events": len(res["sequence"]),
                     "factorisations_per_event": res["factorisations_per_event"],
                     **compare(exact, res)})
    return rows


def summarise(rows: list[dict], stop: str) -> str:
    """Per tolerance: the largest difference over the seeds, the summed wall time over the
    summed exact wall time, the factorisations per event (largest) and the flagged share."""
    seeds = sorted({int(r["seed"]) for r in rows})
    exact_wall = sum(r["wall_s"] for r in rows if r["tolerance"] == 0.0)
    head = " | ".join(h for _, h, _, _ in ERRORS)
    lines = [f"paper, {int(rows[0]['n'])} x {int(rows[0]['n'])} pores, lambda 0.1, eps0 "
             f"{rows[0]['eps0']:g}, to {stop}, one thread, seeds {' '.join(map(str, seeds))}: "
             "differences are the largest over the seeds against the exact run of the same "
             "seed", "",
             f"| tolerance | wall time / exact | {head} | factorisations per event | "
             "flagged events |", "|---" * (5 + len(ERRORS)) + "|"]
    for tol in sorted({r["tolerance"] for r in rows}):
        sel = [r for r in rows if r["tolerance"] == tol]
        wall = sum(r["wall_s"] for r in sel)
        ratio = f"1 ({wall:.1f} s)" if tol == 0.0 else f"{wall / exact_wall:.2f}"
        errors = " | ".join("-" if tol == 0.0 else
                            (f"{100 * max(r[k] for r in sel):.3g} %" if k == "sequence_differs"
                             else f"{max(r[k] for r in sel):.1e}") for k, _, _, _ in ERRORS)
        lines.append(f"| {tol:g} | {ratio} | {errors} | "
                     f"{max(r['factorisations_per_event'] for r in sel):.3f} | "
                     f"{100 * np.mean([r['flagged'] for r in sel]):.3g} % |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, stop: str) -> None:
    """Each error (one panel each) against the wall time over the exact run's: per seed
    (small markers) and the largest over the seeds at the summed time ratio (line),
    each tolerance labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tols = sorted({r["tolerance"] for r in rows} - {0.0})
    seeds = sorted({int(r["seed"]) for r in rows})
    exact_wall = sum(r["wall_s"] for r in rows if r["tolerance"] == 0.0)
    fig, axes = plt.subplots(2, 2, figsize=(10.5, 8.0), constrained_layout=True)
    for ax, (key, _, label, floor) in zip(axes.ravel(), ERRORS):
        for k, seed in enumerate(seeds):
            sel = [r for r in rows if int(r["seed"]) == seed and r["tolerance"] != 0.0]
            ax.scatter([r["time_ratio"] for r in sel], [max(r[key], floor) for r in sel],
                       s=22, marker="os^vD"[k % 5], color=f"C{k % 10}", alpha=0.6,
                       label=f"seed {seed}")
        ratios = [sum(r["wall_s"] for r in rows if r["tolerance"] == t) / exact_wall
                  for t in tols]
        worst = [max(max(r[key] for r in rows if r["tolerance"] == t), floor) for t in tols]
        ax.plot(ratios, worst, "k-", lw=1.2, label="largest over the seeds")
        for t, x, y in zip(tols, ratios, worst):
            ax.annotate(f"{t:g}", (x, y), textcoords="offset points", xytext=(4, 4),
                        fontsize=8)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel("wall time / exact run's (-)")
        ax.set_ylabel(label + " (-)")
    axes[0][0].legend(fontsize=8)
    n = int(rows[0]["n"])
    fig.suptitle(f"vapour.radius_tolerance: error against run time, paper, {n} x {n} pores, "
                 rf"$\lambda$ = 0.1, $\varepsilon_0$ = {rows[0]['eps0']:g}, to {stop}, one thread, "
                 f"{len(seeds)} seeds\n(labels: the tolerance; against the exact path of the "
                 "same seed; differences below 1e-14, and shares below 1e-5, drawn there)",
                 fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--eps0", type=float, default=0.05)
    ap.add_argument("--tolerances", type=float, nargs="+",
                    default=[0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2])
    ap.add_argument("--saturation", type=float, default=None,
                    help="run on to this saturation (default: stop at breakthrough)")
    ap.add_argument("--out", default="reports/tolerance",
                    help="folder for tolerance.csv, .md and .png ('-': print only)")
    ap.add_argument("--summarise-only", action="store_true",
                    help="rebuild tolerance.md and tolerance.png from an existing csv (give "
                         "the --saturation it was measured with, for the titles)")
    args = ap.parse_args(argv)
    out = None if args.out == "-" else Path(args.out)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    if args.summarise_only:
        with open(out / "tolerance.csv", newline="") as fh:
            rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    else:
        run(6, 0.1, args.eps0, 0, {"mechanics__model": "paper"})  # imports, caches: untimed
        rows = []
        for seed in args.seeds:
            case = measure(args, seed)
            if out is not None:
                write_rows(out / "tolerance.csv", case, append=bool(rows))
            rows += case
            print(f"seed {seed}: exact {case[0]['wall_s']:.1f} s", flush=True)
    stop = "breakthrough" if args.saturation is None else f"S = {args.saturation:g}"
    table = summarise(rows, stop)
    print(table)
    if out is not None:
        (out / "tolerance.md").write_text(table)
        plot(rows, out / "tolerance.png", stop)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
