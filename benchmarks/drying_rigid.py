"""Rigid drying to breakthrough, and the price of a per-event vapour re-solve.

    python benchmarks/drying_rigid.py [--repeat 5]

1. Runs the default rigid scene at 50 x 50 and 100 x 100 pores (BL rows = nx) to
   breakthrough: events, wall time, events per second.
2. On the 100 x 100 pattern at breakthrough, times one netmodel vapour solve and one
   OpenPNM FickianDiffusion re-solve of the same network (air pores + all BL cells,
   menisci as fixed-value pores) - what a user assembling the model from OpenPNM would pay
   per event - and prints the ratio. All figures come from this one process.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from netmodel.drying import DryingModel
from netmodel.scene import resolve_scene


def rigid_run(n: int):
    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}"])
    model = DryingModel(scene)
    t0 = time.perf_counter()
    res = model.run()
    wall = time.perf_counter() - t0
    events = len(res.series["time_nd"]) - 1
    return model, res, events, wall


def netmodel_solve_seconds(model: DryingModel, repeat: int) -> float:
    """One fresh assembly + factorisation + solve of the pattern (``vapour.solver =
    "direct"``), the same work as one OpenPNM re-solve."""
    from netmodel.vapour import DirectVapour

    s = model.state
    direct = DirectVapour(model.network, model.vapour.prefactor, s.liquid,
                          s.throat_radius_vertical, s.throat_radius_horizontal)
    m = model.pattern().menisci
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        direct.front_psi(m)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def openpnm_solve_seconds(model: DryingModel, repeat: int) -> float:
    import logging

    import openpnm as op

    logging.getLogger("openpnm").setLevel(logging.ERROR)
    net = model.network
    nx, ny, rows, a = net.nx, net.ny, net.bl_rows, net.a
    c = model.vapour.prefactor
    # one cubic network: y = 0..rows-1 the BL (y = 0 at the outer edge), then the medium
    pn = op.network.Cubic(shape=[nx, rows + ny, 1], spacing=2 * a)
    xy = np.rint(pn["pore.coords"][:, :2] / (2 * a) - 0.5).astype(int)
    conns = pn["throat.conns"]
    p, q = xy[conns[:, 0]], xy[conns[:, 1]]
    g = np.full(pn.Nt, c * 4 * a * a / (2 * a))  # BL links
    vertical = p[:, 0] == q[:, 0]
    y_low = np.maximum(p[:, 1], q[:, 1]) - rows  # medium row of the lower pore
    liquid = model.liquid
    rv, rh = model.throat_radius_vertical, model.throat_radius_horizontal
    in_v = vertical & (y_low >= 0)
    jv, iv = y_low[in_v], p[in_v, 0]
    upper_liquid = np.where(jv >= 1, liquid[np.maximum(jv - 1, 0), iv], False)
    length = np.where(liquid[jv, iv] | upper_liquid, a, 2 * a)
    g[in_v] = c * np.pi * rv[jv, iv] ** 2 / length
    in_h = ~vertical & (p[:, 1] >= rows)
    jh, ih = p[in_h, 1] - rows, np.minimum(p[in_h, 0], q[in_h, 0])
    length = np.where(liquid[jh, ih] | liquid[jh, ih + 1], a, 2 * a)
    g[in_h] = c * np.pi * rh[jh, ih] ** 2 / length
    phase = op.phase.Phase(network=pn)
    phase["throat.diffusive_conductance"] = g
    medium = xy[:, 1] >= rows
    liquid_pores = np.nonzero(medium)[0][liquid[xy[medium, 1] - rows, xy[medium, 0]]]
    edge = np.nonzero(xy[:, 1] == 0)[0]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fd = op.algorithms.FickianDiffusion(network=pn, phase=phase)
        fd.set_value_BC(pores=liquid_pores, values=1.0)
        fd.set_value_BC(pores=edge, values=0.0)
        fd.run()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print("rigid drying to breakthrough (BL rows = nx)")
    print(f"{'pores':>10} {'events':>8} {'wall s':>8} {'events/s':>9} {'S_BT':>7}")
    model = None
    for n in (50, 100):
        model, res, events, wall = rigid_run(n)
        print(f"{n:>4} x {n:<3} {events:>8d} {wall:>8.2f} {events / wall:>9.1f} "
              f"{res.breakthrough['saturation']:>7.4f}")
    ours = netmodel_solve_seconds(model, args.repeat)
    try:
        theirs = openpnm_solve_seconds(model, args.repeat)
    except ImportError:
        print("openpnm not installed (pip install -e '.[test]'): comparison skipped")
        return
    print("\none vapour re-solve, 100 x 100 + 100 BL rows, pattern at breakthrough")
    print(f"  netmodel direct re-solve            : {ours * 1e3:8.2f} ms")
    print(f"  OpenPNM FickianDiffusion (build+run): {theirs * 1e3:8.2f} ms")
    print(f"  ratio OpenPNM / netmodel            : {theirs / ours:8.1f}")


if __name__ == "__main__":
    main()
