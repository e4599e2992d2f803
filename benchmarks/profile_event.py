"""Where an event's time goes: a per-stage profile of one run, in ms per event.

    python benchmarks/profile_event.py [--n 100] [--models rigid paper] [--factorisation auto]
                                       [--kernels auto] [--set KEY=VALUE ...]

Runs the default scene at n x n pores and n BL rows to breakthrough (or to the stop a
``--set stop.*`` gives) in this process, with each stage of the engine wrapped in a timer
(the wrappers cost ~1 us a call, well below the stages they time):

- vapour update: the rates stage (i) minus the refactorisations below (low-rank update,
  solves with the kept factor, psi at the fronts);
- refactorisation: assembling and factorising the kept factor (``_set_base``);
- menisci: the incremental meniscus list and owners (``pattern``);
- advance: critical deficits and the time step (ii);
- invade / split: emptying, redistribution, the ring test and any labelling (iii);
- curvatures: the cluster curvatures and pore pressures (iv);
- mechanics: the coupling's deformation and the throat radii (v).

"other" is the loop's own bookkeeping (records, observers). The shares add up to the
run's wall time (start-up excluded). ``--kernels`` is ``mechanics.kernels`` of the
deformable models (``auto``: the compiled kernels at this size; ``numpy`` for the NumPy
path); a model name may carry its own as ``paper:numpy``.

``--native`` also times, inside each stage, the calls into compiled code: CHOLMOD (the
factorisations, symbolic analyses and solves, through scikit-sparse or netmodel._cholmod,
whose unit solves of the low-rank update and psi0 solves count too;
an analysis begun ahead on that module's worker thread counts only where the
factorisation waits for it), LAPACK's dense solve
(NumPy's ``linalg`` gufunc) and netmodel's compiled kernels (every function of
``netmodel._events`` and of the chain module the run uses). What is left of a stage is its
Python-level work (NumPy calls on small arrays included; the dense products ``@`` of the
low-rank update are counted there too, as they cannot be wrapped). The sum of the native
column is the floor of the loop: what the run would take if every Python-level line cost
nothing. Each wrapped call costs a Python frame and two clock reads more, which land in
both columns. ``--startup`` (with ``--native``) adds the whole command of the same scene
to the first event past S = 0.999 (start-up, the scene's set-up, ~10 events and the
write-out), the minimum of three runs: with the native floor, the least a whole command to
breakthrough could take with this engine's compiled work.
"""

from __future__ import annotations

import argparse
import functools
import os
import subprocess
import sys
import time

STAGES = (("vapour update", "rates"), ("menisci", "pattern"), ("advance", "advance"),
          ("invade / split", "invade"), ("curvatures", "pressures"), ("mechanics", "deform"))


class _TimedCholmod:
    """netmodel._cholmod with its analyses and each factor's factorisation timed (``timed``
    of :func:`_wrap_native`; its solves are timed as the _Factor's). An analysis begun
    ahead runs on the module's worker thread: of it only the hand-over is timed, and the
    wait for it inside the factorisation."""

    def __init__(self, module, timed) -> None:
        self._module = module
        analyse = timed(module.analyse)
        self.analyse = lambda *a, **k: _TimedFactor(analyse(*a, **k), timed)
        self.fill_reducing_order = timed(module.fill_reducing_order)  # the renewals

    def __getattr__(self, name: str):
        return getattr(self._module, name)


class _TimedFactor:
    """A netmodel._cholmod factor whose factorisation, unit solves and psi0 solves are
    timed (its whole solves are timed as the _Factor's that calls it)."""

    def __init__(self, factor, timed) -> None:
        self._factor = factor
        self.factorise = timed(factor.factorise)
        self.unit_solve = timed(factor.unit_solve)  # the low-rank update's columns of W
        self.reach_rows = timed(factor.reach_rows)
        self.solve_tail = timed(factor.solve_tail)  # psi0

    def __call__(self, b):
        return self._factor(b)

    def __getattr__(self, name: str):
        return getattr(self._factor, name)


def _wrap_native(native: dict[str, float], stage: list[str]) -> None:
    """Time every call into compiled code (see the module's text) into ``native`` under
    the stage running (``stage[-1]``)."""
    import numpy.linalg._linalg as linalg

    from netmodel import compiled, vapour

    try:
        import sksparse.cholmod as cholmod
    except ImportError:  # CHOLMOD through netmodel._cholmod alone
        cholmod = None

    def timed(fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                native[stage[-1]] += time.perf_counter() - t
        return wrapper

    # CHOLMOD: the factor and the analysis are imported from the module at each use, the
    # solve is the _Factor's (its one line calls the scikit-sparse factor, or
    # netmodel._cholmod's)
    if cholmod is not None:
        cholmod.cholesky, cholmod.analyze = timed(cholmod.cholesky), timed(cholmod.analyze)
    vapour._Factor.solve = timed(vapour._Factor.solve)
    if compiled.cholmod is not None:  # the kept factor through netmodel._cholmod
        compiled.cholmod = _TimedCholmod(compiled.cholmod, timed)
    umath = linalg._umath_linalg  # the gufuncs np.linalg.solve calls
    linalg._umath_linalg = type("umath", (), {
        name: staticmethod(timed(getattr(umath, name))) if name in ("solve", "solve1")
        else getattr(umath, name) for name in dir(umath) if not name.startswith("__")})
    for module in (compiled.events, compiled._chains):
        if module is None:
            continue
        for name in dir(module):
            fn = getattr(module, name)
            if callable(fn) and not name.startswith("_") and not isinstance(fn, type):
                setattr(module, name, timed(fn))
    if compiled.chains is not None:  # it copied the chain functions when it was made
        compiled.chains = compiled.ChainKernels(compiled._chains)


def scene_settings(n: int, model: str, factorisation: str, kernels: str,
                   settings: tuple[str, ...] = ()) -> list[str]:
    """The profiled scene as ``KEY=VALUE`` settings: n x n pores, n BL rows, the model,
    its factorisation and kernels, then ``settings``."""
    return [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
            f"mechanics.model={model}", f"vapour.factorisation={factorisation}",
            f"mechanics.kernels={kernels}", *settings]


def profile(n: int, model: str, factorisation: str, kernels: str,
            settings: tuple[str, ...] = (),
            native: dict[str, float] | None = None) -> tuple[dict[str, float], int, str, dict]:
    """The run's time per stage (s), its events, the solvers it ran and its breakthrough
    values; with ``native`` (a dict, filled here) also the time of each stage inside
    compiled code (see the module's text)."""
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    stage = ["other"]
    if native is not None:
        native.update({name: 0.0 for name, _ in STAGES}, refactorisation=0.0, other=0.0)
        _wrap_native(native, stage)

    dm = DryingModel(resolve_scene(None, scene_settings(n, model, factorisation, kernels,
                                                        settings)))
    spent = {name: 0.0 for name, _ in STAGES}
    spent["refactorisation"] = 0.0

    def timed(name, fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            stage.append(name)
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t
                stage.pop()
        return wrapper

    for name, method in STAGES:
        setattr(dm, method, timed(name, getattr(dm, method)))
    vap = dm.vapour
    if hasattr(vap, "_set_base"):
        vap._set_base = timed("refactorisation", vap._set_base)
    t0 = time.perf_counter()
    res = dm.run()
    total = time.perf_counter() - t0
    spent["vapour update"] -= spent["refactorisation"]  # _set_base runs inside rates
    spent["other"] = total - sum(spent.values())
    spent["total"] = total
    if native is not None:
        native["total"] = sum(native.values())
    backend = res.timing["vapour_backend"]
    if model != "rigid":
        backend += ", " + res.timing["mechanics_kernels"]
    return spent, res.events, backend, res.breakthrough or {}


def startup(settings: list[str], repeat: int = 3) -> float:
    """The whole command (``python -m netmodel run``, this interpreter) of the scene
    ``settings`` (:func:`scene_settings`) to the first event past S = 0.999, min of
    ``repeat`` runs (s): start-up, set-up, ~10 events, write-out."""
    import tempfile

    times = []
    stop = ["stop.at=saturation", "stop.saturation=0.999"]
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            cmd = [sys.executable, "-m", "netmodel", "run", "--out", os.path.join(tmp, "s.h5"),
                   "--overwrite", *[a for s in settings + stop for a in ("--set", s)]]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--models", nargs="+", default=["rigid", "paper"])
    ap.add_argument("--factorisation", default="auto", choices=("auto", "cholmod", "superlu"))
    ap.add_argument("--kernels", default="auto", choices=("auto", "compiled", "numba", "numpy"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene setting for every model, as for `netmodel run --set` "
                         "(e.g. vapour.radius_tolerance=3e-3)")
    ap.add_argument("--native", action="store_true",
                    help="also the time inside compiled code per stage, and the floor")
    ap.add_argument("--startup", action="store_true",
                    help="with --native: the whole command's floor to breakthrough")
    args = ap.parse_args()
    if len(args.models) > 1 and args.native:
        ap.error("--native wraps this process's modules: give one model a run")
    if args.startup and not args.native:
        ap.error("--startup adds to the floor of --native: give both")
    rows, natives = {}, {}
    for name in args.models:
        model, _, kernels = name.partition(":")
        natives[name] = {} if args.native else None
        rows[name] = profile(args.n, model, args.factorisation, kernels or args.kernels,
                             tuple(args.set), natives[name])
    names = [name for name, _ in STAGES] + ["refactorisation", "other", "total"]
    head = " ".join(f"{m + ' (' + str(rows[m][1]) + ' events, ' + rows[m][2] + ')':>34}"
                    for m in rows)
    stop = ("" if any(s.startswith("stop.") for s in args.set) else ", to breakthrough")
    print(f"{args.n} x {args.n} pores, {args.n} BL rows{stop}"
          f"{''.join(', ' + s for s in args.set)}; ms per event (share of the loop)")
    print(f"{'stage':>16} {head}")
    for name in names:
        cells = []
        for spent, events, *_ in rows.values():
            cells.append(f"{1e3 * spent[name] / events:>24.3f} ({100 * spent[name] / spent['total']:5.1f} %)")
        print(f"{name:>16} {' '.join(cells)}")
    if not args.native:
        return
    name = args.models[0]
    spent, events, _, breakthrough = rows[name]
    native = natives[name]
    print(f"\n{name}: ms per event inside compiled code (CHOLMOD, LAPACK, netmodel's kernels) "
          "and the rest (Python level)")
    print(f"{'stage':>16} {'compiled':>10} {'Python':>10}")
    for stage in names:
        print(f"{stage:>16} {1e3 * native[stage] / events:>10.3f} "
              f"{1e3 * (spent[stage] - native[stage]) / events:>10.3f}")
    floor = native["total"]
    if breakthrough:  # the wrapped run's answer, to compare with an unwrapped one
        print(f"the run: S_BT {breakthrough['saturation']!r}, "
              f"t~_BT {breakthrough['time_nd']!r}")
    print(f"loop floor (compiled code only): {floor:.3f} s of the loop's {spent['total']:.3f} s "
          f"({events} events)")
    if args.startup:
        model, _, kernels = name.partition(":")
        first = startup(scene_settings(args.n, model, args.factorisation,
                                       kernels or args.kernels, tuple(args.set)))
        print(f"whole command to S = 0.999 (start-up, set-up, write-out), min of 3: "
              f"{first:.3f} s; floor of the whole command: {first + floor:.3f} s")


if __name__ == "__main__":
    main()
