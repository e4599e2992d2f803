"""Whole runs with one BLAS thread (the engine's default) against the BLAS library's own
thread count, in this process, as a ratio.

    python benchmarks/blas_threads.py [--n 100] [--models rigid paper] [--repeat 2]

Runs the default scene at n x n pores and n BL rows to breakthrough, alternating the two
settings (one, own, one, own, ...) so that drift of a shared machine hits both alike, and
prints the loop time of each (start-up excluded), the ratio own / one, and whether the two
runs invaded the same pores (they must: the thread count changes no arithmetic that decides
an event; the series may differ at rounding, which BLAS threading reorders).
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np


def loop_seconds(n: int, model: str, threaded: bool) -> tuple[float, np.ndarray]:
    import netmodel.drying as drying
    from netmodel.blas import single_threaded_blas
    from netmodel.scene import resolve_scene

    drying.single_threaded_blas = contextlib.nullcontext if threaded else single_threaded_blas
    try:
        scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}",
                                     f"boundary_layer.rows={n}", f"mechanics.model={model}"])
        model_ = drying.DryingModel(scene)
        t0 = time.perf_counter()
        res = model_.run()
        return time.perf_counter() - t0, np.asarray(res.series["invaded_pore"])
    finally:
        drying.single_threaded_blas = single_threaded_blas


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--models", nargs="+", default=["rigid", "paper"])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    from threadpoolctl import threadpool_info

    threads = {i["internal_api"]: i["num_threads"] for i in threadpool_info()}
    print(f"{args.n} x {args.n} pores, {args.n} BL rows, to breakthrough; BLAS libraries "
          f"and their own threads: {threads}")
    print(f"{'model':>8} {'one thread s':>13} {'own threads s':>14} {'own / one':>10} "
          f"{'same invasions':>15}")
    for model in args.models:
        one, own, same = [], [], True
        for _ in range(args.repeat):
            t1, seq1 = loop_seconds(args.n, model, threaded=False)
            t2, seq2 = loop_seconds(args.n, model, threaded=True)
            one.append(t1)
            own.append(t2)
            same &= bool(np.array_equal(seq1, seq2))
        ratio = float(np.median(np.array(own) / np.array(one)))
        print(f"{model:>8} {min(one):13.2f} {min(own):14.2f} {ratio:10.2f} {str(same):>15}")


if __name__ == "__main__":
    main()
