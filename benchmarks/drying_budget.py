"""The approximation budget on what users measure: S_BT, t~_BT, e~_BT and the invasion
sequence of each mechanics approximation against the most exact model that converges,
with its run time.

    python benchmarks/drying_budget.py [--sizes 30 50] [--lambdas 0.01 0.1]
        [--eps0 0.01 0.02 0.05] [--seeds 5] [--newton-size 30] [--newton-eps0 0.05]
        [--out reports/budget]

For every (size n, lambda, eps0, seed) the default scene at n x n pores and n BL rows runs to
breakthrough once per variant, all in this process:

- the reference, the most exact model that converges: ``newton_2d`` (full 2-D Hertz
  equilibrium) when its run has no unconverged and no unstable event, else ``chain_exact``
  with ``mechanics.aperture = "exact"`` (exact chain equilibrium, exact window geometry);
- ``paper`` with ``mechanics.substeps`` 1, 4, 16 (Taylor-linearised springs, Eq. 7);
- ``paper`` with ``mechanics.aperture = "exact"``;
- ``paper`` with ``mechanics.linear_range`` 0.1 and 0.5 (the fallback threshold; 0.25 is
  the default);
- ``paper`` with ``vapour.radius_tolerance`` 1e-4 and 1e-3 (conductances kept until a throat
  moved by that fraction);
- ``chain_exact`` (Eq. 7 apertures).

``newton_2d`` runs only at ``--newton-size`` and ``--newton-eps0`` (at 30 x 30 it takes
about a minute per run at eps0 0.02 and more below, with most events unstable). Per variant and point the script reports the mean over seeds of |dS_BT|,
|dt~_BT|, |de~_BT|, the share of invasion positions that differ from the reference's
sequence (compared up to the shorter one), the wall time over the reference's, and the share
of the variant's events the model flags (a particle moved > 0.5 R, or an open contact).
Writes ``budget.csv`` (one row per run), ``budget.md`` (the table) and ``budget.png``
(error against run time) into ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

import netmodel

VARIANTS = {
    "paper (substeps 1)": {"mechanics__model": "paper", "mechanics__substeps": 1},
    "paper (substeps 4)": {"mechanics__model": "paper", "mechanics__substeps": 4},
    "paper (substeps 16)": {"mechanics__model": "paper", "mechanics__substeps": 16},
    "paper + exact aperture": {"mechanics__model": "paper", "mechanics__aperture": "exact"},
    "paper (linear_range 0.1)": {"mechanics__model": "paper", "mechanics__linear_range": 0.1},
    "paper (linear_range 0.5)": {"mechanics__model": "paper", "mechanics__linear_range": 0.5},
    "paper (radius_tolerance 1e-4)": {"mechanics__model": "paper",
                                      "vapour__radius_tolerance": 1e-4},
    "paper (radius_tolerance 1e-3)": {"mechanics__model": "paper",
                                      "vapour__radius_tolerance": 1e-3},
    "chain_exact": {"mechanics__model": "chain_exact"},
}
CHAIN_REFERENCE = {"mechanics__model": "chain_exact", "mechanics__aperture": "exact"}
NEWTON = {"mechanics__model": "newton_2d"}


def run(n: int, lam: float, eps0: float, seed: int, overrides: dict) -> dict:
    t = time.perf_counter()
    res = netmodel.run(None, network__nx=n, network__ny=n, boundary_layer__rows=n,
                       disorder__lambda=lam, grains__eps0=eps0, disorder__seed=seed,
                       **overrides)
    wall = time.perf_counter() - t
    bt = res.breakthrough or {"saturation": np.nan, "time_nd": np.nan, "rate_nd": np.nan}
    s = res.series
    flagged = (s["max_displacement_over_R"][1:] > 0.5) | (s["open_contacts"][1:] > 0)
    flags = res.mechanics_flags
    return {"S_BT": bt["saturation"], "t_BT": bt["time_nd"], "e_BT": bt["rate_nd"],
            "sequence": s["invaded_pore"][1:], "wall_s": wall,
            "factorisations_per_event": res.timing["vapour_factorisations"] / max(res.events, 1),
            "flagged": float(flagged.mean()) if flagged.size else 0.0,
            "converged": flags.get("unconverged_events", 0) == 0
            and flags.get("unstable_events", 0) == 0}


def compare(ref: dict, var: dict) -> dict:
    m = min(len(ref["sequence"]), len(var["sequence"]))
    differ = float(np.mean(ref["sequence"][:m] != var["sequence"][:m])) if m else 1.0
    return {"dS_BT": abs(var["S_BT"] - ref["S_BT"]), "dt_BT": abs(var["t_BT"] - ref["t_BT"]),
            "de_BT": abs(var["e_BT"] - ref["e_BT"]), "sequence_differs": differ,
            "time_ratio": var["wall_s"] / ref["wall_s"], "flagged": var["flagged"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[30, 50])
    ap.add_argument("--lambdas", type=float, nargs="+", default=[0.01, 0.1])
    ap.add_argument("--eps0", type=float, nargs="+", default=[0.01, 0.02, 0.05])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--newton-size", type=int, default=30,
                    help="the one size at which newton_2d is tried as the reference")
    ap.add_argument("--newton-eps0", type=float, nargs="+", default=[0.05],
                    help="the eps0 values at which newton_2d is tried (below them it spends "
                         "minutes per run on unstable tangents and open contacts)")
    ap.add_argument("--out", default="reports/budget")
    ap.add_argument("--summarise-only", action="store_true",
                    help="rebuild budget.md and budget.png from an existing budget.csv")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.summarise_only:  # imports and caches, untimed
        for overrides in (CHAIN_REFERENCE, NEWTON, *VARIANTS.values()):
            run(6, 0.1, 0.05, 0, overrides)
    csv_path = out / "budget.csv"
    if args.summarise_only:
        with open(csv_path, newline="") as fh:
            rows = [{k: (v if k in ("variant", "reference") else float(v)) for k, v in r.items()}
                    for r in csv.DictReader(fh)]
    else:
        rows = []
        # seeds outermost: an interrupted run still covers every point with the seeds done
        for seed in range(args.seeds):
            for n in args.sizes:
                for lam in args.lambdas:
                    for eps0 in args.eps0:
                        case = point(args, n, lam, eps0, seed)
                        write_rows(csv_path, case, append=bool(rows))
                        rows += case
    table = summarise(rows)
    (out / "budget.md").write_text(table)
    print(table)
    plot(rows, out / "budget.png")
    return 0


def point(args, n: int, lam: float, eps0: float, seed: int) -> list[dict]:
    """Every variant of one (n, lambda, eps0, seed) against its reference."""
    rows = []
    ref_name, ref = "chain_exact + exact aperture", run(n, lam, eps0, seed, CHAIN_REFERENCE)
    chain_ref = ref
    base = {"n": n, "lambda": lam, "eps0": eps0, "seed": seed}
    if n == args.newton_size and eps0 in args.newton_eps0:
        newton = run(n, lam, eps0, seed, NEWTON)
        if newton["converged"]:
            ref_name, ref = "newton_2d", newton
        else:  # reported against the chain reference, flagged
            rows.append({**base, "variant": "newton_2d (unconverged/unstable)",
                         "reference": "chain_exact + exact aperture",
                         **compare(chain_ref, newton)})
    variants = dict(VARIANTS)
    if ref_name == "newton_2d":
        variants["chain_exact + exact aperture"] = None
    for name, overrides in variants.items():
        var = chain_ref if overrides is None else run(n, lam, eps0, seed, overrides)
        rows.append({**base, "variant": name, "reference": ref_name, **compare(ref, var)})
    print(f"n {n} lambda {lam} eps0 {eps0} seed {seed}: reference {ref_name}, "
          f"{ref['wall_s']:.1f} s", flush=True)
    return rows


def write_rows(path: Path, rows: list[dict], append: bool) -> None:
    with open(path, "a" if append else "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        if not append:
            writer.writeheader()
        writer.writerows(rows)


def summarise(rows: list[dict]) -> str:
    """Per variant and eps0 (over sizes, lambdas and seeds): mean and max of each error,
    the median time ratio and the mean flagged share."""
    names = list(dict.fromkeys(r["variant"] for r in rows))
    lines = ["| variant | eps0 | runs | mean \\|dS_BT\\| (max) | mean \\|dt~_BT\\| (max) | "
             "mean \\|de~_BT\\| (max) | invasion positions that differ | wall time / "
             "reference (median) | flagged events |", "|---|---|---|---|---|---|---|---|---|"]
    groups = [(name, eps0) for eps0 in sorted({r["eps0"] for r in rows}) for name in names]
    for name, eps0 in groups:
        sel = [r for r in rows if r["variant"] == name and r["eps0"] == eps0]
        if not sel:
            continue

        def stat(key):
            v = np.array([r[key] for r in sel], dtype=float)
            return f"{np.nanmean(v):.3g} ({np.nanmax(v):.3g})"

        lines.append(f"| {name} | {eps0:g} | {len(sel)} | {stat('dS_BT')} | {stat('dt_BT')} | "
                     f"{stat('de_BT')} | {np.mean([r['sequence_differs'] for r in sel]):.1%} | "
                     f"{np.median([r['time_ratio'] for r in sel]):.2f} | "
                     f"{np.mean([r['flagged'] for r in sel]):.1%} |")
    return "\n".join(lines) + "\n"


#: what the budget figure plots against run time, one row of panels each
PLOTTED = (("dS_BT", r"mean $|\Delta S_{BT}|$"), ("dt_BT", r"mean $|\Delta \tilde t_{BT}|$"),
           ("de_BT", r"mean $|\Delta \tilde e_{BT}|$"),
           ("sequence_differs", "invasion positions\nthat differ (share)"))
FLOOR = 1e-6  #: values below are drawn at this level (log axes)


def plot(rows: list[dict], path: Path) -> None:
    """Each error of the drying outputs (rows: |dS_BT|, |dt~_BT|, |de~_BT|, the share of
    invasion positions that differ) against the median time ratio, one column per eps0
    (the regimes differ: the share of flagged events is in each column's title)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator

    names = list(dict.fromkeys(r["variant"] for r in rows))
    eps = sorted({r["eps0"] for r in rows})
    sizes = sorted({int(r["n"]) for r in rows})
    lams = sorted({r["lambda"] for r in rows})
    seeds = len({r["seed"] for r in rows})
    fig, axes = plt.subplots(len(PLOTTED), len(eps), figsize=(3.9 * len(eps) + 2.6, 11.5),
                             constrained_layout=True, squeeze=False)
    plain = FuncFormatter(lambda x, _: f"{x:g}")
    for col, e in enumerate(eps):
        flagged = np.mean([r["flagged"] for r in rows if r["eps0"] == e
                           and r["variant"] == "paper (substeps 1)"] or [np.nan])
        for row, (key, label) in enumerate(PLOTTED):
            ax = axes[row][col]
            for k, name in enumerate(names):
                sel = [r for r in rows if r["variant"] == name and r["eps0"] == e]
                if not sel:
                    continue
                ratio = np.median([r["time_ratio"] for r in sel])
                value = np.nanmean([r[key] for r in sel])
                ax.scatter(ratio, max(value, FLOOR), marker="os^vD<>px*h"[k % 11], s=45,
                           label=name, color=f"C{k % 10}")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(plain)
            ax.xaxis.set_minor_formatter(FuncFormatter(lambda x, _: ""))
            ax.grid(True, which="both", alpha=0.3)
            if col == 0:
                ax.set_ylabel(label + " (-)")
            if row == len(PLOTTED) - 1:
                ax.set_xlabel("wall time / reference (median over runs, -)")
            if row == 0:
                ax.set_title(rf"$\varepsilon_0$ = {e:g} (paper: {flagged:.0%} of events "
                             "flagged)", fontsize=10)
    seen: dict = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    fig.legend(list(seen.values()), list(seen), fontsize=8, loc="outside right center")
    fig.suptitle("Drying outputs: error of each mechanics approximation against its run time, "
                 f"{' and '.join(f'{n} x {n}' for n in sizes)} pores, "
                 rf"$\lambda$ = {' and '.join(f'{v:g}' for v in lams)}, {seeds} seeds"
                 f"\n(reference: the most exact model that converges; values below {FLOOR:g} "
                 f"drawn at {FLOOR:g})", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
