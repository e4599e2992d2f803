"""Rigid drying to breakthrough, and the per-event vapour cost against an OpenPNM re-solve.

    python benchmarks/drying_rigid.py [--repeat 3] [--patterns 5]

1. Runs the default rigid scene at 50 x 50 and 100 x 100 pores (BL rows = nx) to
   breakthrough: events, wall time, events per second, and the engine's vapour time per
   event (``/timing``: the incremental path, as a run pays it).
2. Takes ``--patterns`` patterns of the 100 x 100 run (evenly spaced events up to
   breakthrough) and, cycling through them so that no two consecutive solves share a
   matrix, times per pattern:
   - OpenPNM ``FickianDiffusion`` on the same system (air pores + every BL cell + the outer
     edge half a cell beyond the last BL row, menisci as fixed-value pores), build and run:
     what a user assembling the model from OpenPNM pays per event;
   - OpenPNM's solver alone on that algorithm's own matrix (``fd.A``, ``fd.b``), i.e.
     without its Python overhead;
   - netmodel's direct re-solve (fresh assembly and factorisation, ``vapour.solver =
     "direct"``, the previous engine's per-event cost).
   The total evaporation rate of OpenPNM and netmodel is compared on every pattern (they
   solve the same equations, so it must agree to rounding).

Everything is pinned to one thread (the script re-executes itself with OMP / MKL /
OpenBLAS thread counts of 1), and all figures come from this one process.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

_THREADS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
if any(os.environ.get(v) != "1" for v in _THREADS):  # before numpy loads a BLAS
    os.environ.update({v: "1" for v in _THREADS})
    os.execv(sys.executable, [sys.executable, *sys.argv])

import numpy as np  # noqa: E402

from netmodel.drying import DryingModel  # noqa: E402
from netmodel.scene import resolve_scene  # noqa: E402


class Patterns:
    """Observer keeping copies of the occupancy at chosen event counts."""

    def __init__(self, at):
        self.at, self.kept = set(at), []

    def on_advance(self, *a):
        pass

    def on_record(self, model, record):
        if model.state.events in self.at:
            self.kept.append(model.state.liquid.copy())


def rigid_run(n: int, observers=()):
    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}"])
    model = DryingModel(scene, observers=list(observers))
    t0 = time.perf_counter()
    res = model.run()
    wall = time.perf_counter() - t0
    events = len(res.series["time_nd"]) - 1
    return model, res, events, wall


def netmodel_direct(model: DryingModel, liquid: np.ndarray) -> tuple[float, float]:
    """(seconds, total evaporation kg/s) of one fresh assembly + factorisation + solve."""
    from netmodel.vapour import DirectVapour, find_menisci

    s = model.state
    rv, rh = s.throat_radius_vertical, s.throat_radius_horizontal
    m = find_menisci(liquid, rv, rh, model.key_v, model.key_h)
    direct = DirectVapour(model.network, model.vapour.prefactor, liquid, rv, rh)
    t0 = time.perf_counter()
    psi = direct.front_psi(m)
    seconds = time.perf_counter() - t0
    g_m = model.vapour.prefactor * np.pi * m.radius ** 2 / model.network.a
    return seconds, float(np.sum(g_m * psi))


class OpenPNMSystem:
    """The same vapour system as an OpenPNM cubic network (row 0: the outer edge)."""

    def __init__(self, model: DryingModel):
        import logging

        import openpnm as op

        logging.getLogger("openpnm").setLevel(logging.ERROR)
        self.op, self.model = op, model
        net = model.network
        nx, ny, rows, a = net.nx, net.ny, net.bl_rows, net.a
        self.rows = rows
        self.pn = op.network.Cubic(shape=[nx, 1 + rows + ny, 1], spacing=2 * a)
        self.xy = np.rint(self.pn["pore.coords"][:, :2] / (2 * a) - 0.5).astype(int)
        conns = self.pn["throat.conns"]
        self.p, self.q = self.xy[conns[:, 0]], self.xy[conns[:, 1]]
        self.edge = np.nonzero(self.xy[:, 1] == 0)[0]

    def conductance(self, liquid: np.ndarray) -> np.ndarray:
        m, (p, q), rows = self.model, (self.p, self.q), self.rows
        a, c = m.network.a, m.vapour.prefactor
        g = np.full(len(p), c * 4 * a * a / (2 * a))  # BL cell - BL cell
        vertical = p[:, 0] == q[:, 0]
        y_low = np.maximum(p[:, 1], q[:, 1])
        g[vertical & (y_low == 1)] = c * 4 * a * a / a  # last BL row - outer edge: a / 2 cell
        rv, rh = m.state.throat_radius_vertical, m.state.throat_radius_horizontal
        in_v = vertical & (y_low >= 1 + rows)  # throats of the medium's top rows and below
        jv, iv = y_low[in_v] - 1 - rows, p[in_v, 0]
        upper_liquid = np.where(jv >= 1, liquid[np.maximum(jv - 1, 0), iv], False)
        length = np.where(liquid[jv, iv] | upper_liquid, a, 2 * a)
        g[in_v] = c * np.pi * rv[jv, iv] ** 2 / length
        in_h = ~vertical & (p[:, 1] >= 1 + rows)
        jh, ih = p[in_h, 1] - 1 - rows, np.minimum(p[in_h, 0], q[in_h, 0])
        length = np.where(liquid[jh, ih] | liquid[jh, ih + 1], a, 2 * a)
        g[in_h] = c * np.pi * rh[jh, ih] ** 2 / length
        # a link between two liquid pores carries nothing (both are fixed at phi = 1)
        return g

    def solve(self, liquid: np.ndarray) -> tuple[float, float, float]:
        """(build-and-run seconds, solver-only seconds, total evaporation kg/s)."""
        op = self.op
        medium = self.xy[:, 1] >= 1 + self.rows
        idx = np.nonzero(medium)[0]
        liquid_pores = idx[liquid[self.xy[idx, 1] - 1 - self.rows, self.xy[idx, 0]]]
        t0 = time.perf_counter()
        phase = op.phase.Phase(network=self.pn)
        phase["throat.diffusive_conductance"] = self.conductance(liquid)
        fd = op.algorithms.FickianDiffusion(network=self.pn, phase=phase)
        fd.set_value_BC(pores=liquid_pores, values=1.0)
        fd.set_value_BC(pores=self.edge, values=0.0)
        fd.run()
        full = time.perf_counter() - t0
        rate = float(np.sum(fd.rate(pores=liquid_pores)))
        A, b = fd.A.tocsr(), np.asarray(fd.b, dtype=float)
        try:  # a fresh solver instance: pypardiso's module solver keeps the factor of fd.run
            import pypardiso

            solver = pypardiso.PyPardisoSolver()
            t0 = time.perf_counter()
            solver.factorize(A)
            solver.solve(A, b)
        except ImportError:
            import scipy.sparse.linalg as spla

            t0 = time.perf_counter()
            spla.spsolve(A.tocsc(), b)
        only = time.perf_counter() - t0
        return full, only, rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="passes over the patterns")
    ap.add_argument("--patterns", type=int, default=5)
    args = ap.parse_args()
    print("rigid drying to breakthrough (BL rows = nx), one thread")
    print(f"{'pores':>10} {'events':>8} {'wall s':>8} {'events/s':>9} {'vapour ms/event':>16}")
    model = keep = None
    for n in (50, 100):
        keep = Patterns(np.linspace(1, 4700 if n == 100 else 1100, args.patterns).astype(int))
        model, res, events, wall = rigid_run(n, [keep] if n == 100 else [])
        per_event = res.timing["vapour_solve_s"] / events
        print(f"{n:>4} x {n:<3} {events:>8d} {wall:>8.2f} {events / wall:>9.1f} "
              f"{1e3 * per_event:>16.3f}  ({res.timing['vapour_backend']})")
    try:
        system = OpenPNMSystem(model)
    except ImportError:
        print("openpnm not installed (pip install -e '.[test]'): comparison skipped")
        return
    full, only, ours, worst = [], [], [], 0.0
    for _ in range(args.repeat):
        for liquid in keep.kept:  # a different pattern every call
            f, o, rate_theirs = system.solve(liquid)
            t, rate_ours = netmodel_direct(model, liquid)
            full.append(f)
            only.append(o)
            ours.append(t)
            worst = max(worst, abs(rate_theirs - rate_ours) / abs(rate_ours))
    med = statistics.median
    incr = res.timing["vapour_solve_s"] / events
    print(f"\nper-event vapour cost, 100 x 100 + 100 BL rows, {len(keep.kept)} patterns x "
          f"{args.repeat} (median)")
    print(f"  OpenPNM FickianDiffusion, build + run : {med(full) * 1e3:9.2f} ms")
    print(f"  OpenPNM solver alone (its A, b, fresh): {med(only) * 1e3:9.2f} ms")
    print(f"  netmodel direct re-solve              : {med(ours) * 1e3:9.2f} ms")
    print(f"  netmodel incremental (the run's mean) : {incr * 1e3:9.3f} ms")
    print(f"  OpenPNM build+run / incremental       : {med(full) / incr:9.1f}")
    print(f"  OpenPNM solver / incremental          : {med(only) / incr:9.1f}")
    print(f"  direct re-solve / incremental         : {med(ours) / incr:9.1f}")
    print(f"  total evaporation, OpenPNM vs netmodel: {worst:.1e} relative (largest)")


if __name__ == "__main__":
    main()
