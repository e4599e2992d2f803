"""YADE worker: static equilibrium of a sphere packing, run by the system interpreter.

Usage::

    /usr/bin/python3.11 yade_worker.py IN.npz OUT.npz [PRECISION]

PRECISION is the YADE build (double, longdouble, float128, mpfr150; default double).
This script is the only place that imports YADE. It must not import netmodel or h5py:
it needs only the standard library, numpy and yade, all from the system interpreter.

Input (IN.npz, YADE axes, SI units): ``positions`` (n, 3) m, ``radius`` m, ``young`` Pa
(the model's Hertz E), ``blocked`` (n, 3) bool (translations x, y, z), ``forces`` (n, 3) N,
``pairs`` (m, 2) int (the contacts the scene is meant to have), and the run settings
``tolerance``, ``max_steps``, ``wall_cap_s``, ``buckle_threshold`` (in units of R),
``damping``, ``density`` (kg/m^3), ``chunk_steps``, ``dt_factor``, and optionally
``record_tolerances`` (k,): residual levels at which to keep a checkpoint, and the
quasi-static ramp and stability test (see :func:`run`): ``ramp_stages``,
``stage_tolerance``, ``runaway_threshold`` (R), ``perturbation_m`` (m, 0 = no test),
``perturbation_growth_limit``.

Output (OUT.npz, always written unless the process is killed): ``status`` one of
converged | not_converged | buckled | crashed | yade_missing, ``reason`` (for
not_converged: step_cap | wall_cap), ``message``, ``buckling_criterion`` (which test called
it buckled, "" if none), ``perturbation_growth``, ``ramp_stages``, final ``positions`` (n, 3)
m, ``residual``, ``steps``, ``wall_time`` s, ``history`` (k, 3) [step, residual, max|u|/R],
the contact-set
check ``extra_contacts`` / ``missing_contacts`` (k, 2) body ids, and YADE's version.
Checkpoints: for every entry of ``record_tolerances`` that the residual reached, the state
at the first convergence check where residual <= that tolerance, i.e. exactly what a run
stopped at that tolerance would have returned: ``checkpoint_tolerance`` (c,),
``checkpoint_steps`` (c,), ``checkpoint_time`` (c,) s of stepping, ``checkpoint_residual``
(c,), ``checkpoint_positions`` (c, n, 3) m.

Residual (dimensionless): max over free degrees of freedom of |sum of contact forces +
external force|, divided by the mean magnitude of the contact forces. Contact forces come
from YADE's interactions (phys.normalForce + phys.shearForce) at the last force evaluation;
blocked degrees of freedom are left out, so wall reactions do not pollute it (unlike
``unbalancedForce()``).
"""

import os
import sys
import time
import traceback

import numpy as np

YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-{precision}/py"

# Tolerance of the force-container self-check: YADE's per-body total force must equal the
# sum of its interaction forces plus the permanent external force up to summation rounding.
CONTAINER_CHECK_RTOL = 1e-9


def import_yade(precision):
    """Import YADE's Python module for one precision build; return the names used here."""
    sys.path.insert(0, YADE_PY.format(precision=precision))
    import yade  # noqa: F401  (boots the plugins, puts O in builtins)
    from yade import utils
    from yade import wrapper
    from yade.minieigenHP import Vector3
    return yade, utils, wrapper, Vector3


def blocked_string(flags):
    """YADE blockedDOFs string for translation flags (x, y, z); rotations always blocked."""
    return "".join(c for c, f in zip("xyz", flags) if f) + "XYZ"


def build_scene(O, utils, w, Vector3, prob):
    """Create material, spheres, permanent loads and engines; return the body ids."""
    E = float(prob["young"])
    R = float(prob["radius"])
    # YADE's Hertz-Mindlin uses E* = E_mat / (2 (1 - nu^2)) and R* = R/2 for two equal
    # spheres, so young = 2E with nu = 0 gives exactly f = (4/3) sqrt(R/2) E h^{3/2}.
    mat = O.materials.append(w.FrictMat(young=2.0 * E, poisson=0.0, frictionAngle=0.0,
                                        density=float(prob["density"])))
    ids = []
    for p, flags in zip(prob["positions"], prob["blocked"]):
        b = utils.sphere(Vector3(float(p[0]), float(p[1]), float(p[2])), R, material=mat)
        b.state.blockedDOFs = blocked_string(flags)
        ids.append(O.bodies.append(b))
    for i, f in zip(ids, prob["forces"]):
        if np.any(f != 0):
            O.forces.setPermF(i, Vector3(float(f[0]), float(f[1]), float(f[2])))
    # Detection factors of exactly 1: an interaction exists only while spheres overlap, so
    # an opening contact is erased (zero force, no tension) and re-detected when it closes.
    # The collider's default verlet distance keeps bounding boxes enlarged by R/2, which is
    # exact for displacements between collider runs (the collider re-runs when needed).
    O.engines = [
        w.ForceResetter(),
        w.InsertionSortCollider([w.Bo1_Sphere_Aabb(aabbEnlargeFactor=1.0)]),
        w.InteractionLoop([w.Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=1.0)],
                          [w.Ip2_FrictMat_FrictMat_MindlinPhys()],
                          [w.Law2_ScGeom_MindlinPhys_Mindlin()]),
        w.NewtonIntegrator(damping=float(prob["damping"])),
    ]
    O.dt = float(prob["dt_factor"]) * utils.PWaveTimeStep()
    return ids


def read_positions(O, ids):
    """Current sphere centres (n, 3), float64 (m)."""
    return np.array([tuple(O.bodies[i].state.pos) for i in ids], dtype=float).reshape(-1, 3)


def contact_state(O, index, ext):
    """Net force per body from the real interactions plus external loads.

    index: (max id + 1,) array, body id -> row. Returns (net (n, 3) N, mean contact force
    magnitude N, list of (id1, id2) in contact). One Python pass collects the interaction
    forces; the sums are numpy (np.add.at, so repeated bodies accumulate).
    """
    id1, id2, forces = [], [], []
    for inter in O.interactions:
        if not inter.isReal:
            continue
        F = inter.phys.normalForce + inter.phys.shearForce
        id1.append(inter.id1)
        id2.append(inter.id2)
        forces.append((F[0], F[1], F[2]))
    net = ext.copy()
    if not forces:
        return net, 0.0, []
    f = np.array(forces, dtype=float)
    k1, k2 = index[np.array(id1)], index[np.array(id2)]
    np.add.at(net, k2, f)  # id2 is pushed along +F, id1 along -F
    np.subtract.at(net, k1, f)
    mean = float(np.mean(np.sqrt(np.sum(f * f, axis=1))))
    pairs = [(min(a, b), max(a, b)) for a, b in zip(id1, id2)]
    return net, mean, pairs


def container_mismatch(O, ids, net, free, scale):
    """Largest |YADE total force - (contact + external)| on free DOFs, relative to scale."""
    rows = [k for k in range(len(ids)) if free[k].any()]
    if not rows:
        return 0.0
    f = np.array([tuple(O.forces.f(ids[k])) for k in rows], dtype=float)
    diff = np.where(free[rows], np.abs(f - net[rows]), 0.0)
    return float(np.max(diff)) / scale


def contact_set_check(pos, pairs_expected, pairs_real, R):
    """Compare YADE's contacts with the expected neighbour pairs overlapping at ``pos``.

    Returns (extra, missing): real interactions that are not expected pairs, and expected
    pairs that overlap (h > 0) but have no interaction. Both (k, 2) int arrays.
    """
    expected = {(min(a, b), max(a, b)) for a, b in pairs_expected}
    real = set(pairs_real)
    extra = sorted(real - expected)
    missing = []
    for a, b in sorted(expected - real):
        if 2 * R - np.linalg.norm(pos[a] - pos[b]) > 0:
            missing.append((a, b))
    return (np.array(extra, dtype=int).reshape(-1, 2), np.array(missing, dtype=int).reshape(-1, 2))


def _set_loads(O, ids, forces, fraction, Vector3):
    """Permanent loads = fraction * forces (N) on every body with a non-zero load."""
    for i, f in zip(ids, forces):
        if np.any(f != 0):
            O.forces.setPermF(i, Vector3(float(fraction * f[0]), float(fraction * f[1]),
                                         float(fraction * f[2])))


def _perturb(O, ids, free, amplitude, seed, Vector3):
    """Move every free DOF by a uniform random offset in [-amplitude, amplitude] (m) and
    zero the velocities; returns nothing (the state is changed in place)."""
    rng = np.random.default_rng(seed)
    kick = rng.uniform(-amplitude, amplitude, size=(len(ids), 3)) * free
    for i, d in zip(ids, kick):
        s = O.bodies[i].state
        s.pos = Vector3(float(s.pos[0] + d[0]), float(s.pos[1] + d[1]), float(s.pos[2] + d[2]))
        s.vel = Vector3(0.0, 0.0, 0.0)


def run(prob, precision):
    """Build the scene, ramp the load, equilibrate, test the equilibrium; return output dict.

    The load is applied in ``ramp_stages`` equal increments (quasi-static: each stage is
    brought to a residual of ``stage_tolerance`` before the next one; the last stage to
    ``tolerance``), so a dynamic overshoot of a load applied at once cannot carry the
    packing off its equilibrium. Buckling is decided from where the packing ends, and the
    criterion that decided is returned as ``buckling_criterion``:

    - ``converged_off_lattice``: the full-load equilibrium has a particle more than
      ``buckle_threshold`` R from its start;
    - ``runaway``: while stepping a particle moved more than ``runaway_threshold`` R (no
      lattice equilibrium is that far; the packing is collapsing);
    - ``perturbation_grew``: the full-load equilibrium is unstable: every free DOF displaced
      by up to ``perturbation_m`` (m), the packing did not come back (it moved by more than
      ``perturbation_growth_limit`` times the kick) and did not settle on the lattice.
      A perturbation that grew but settled on another equilibrium on the lattice returns
      that equilibrium (status converged, ``perturbation_growth`` says how far it moved).

    ``""``: not buckled. ``perturbation_growth`` = max |x_after - x_before| / kick (NaN
    when not tested). A stable equilibrium that came back is returned as it was before the
    kick, so a run's checkpoints stay exactly what a run stopped at that tolerance returns.
    """
    t_start = time.monotonic()
    try:
        yade, utils, w, Vector3 = import_yade(precision)
    except Exception as exc:  # noqa: BLE001 - any failure to import means YADE is unusable
        return {"status": "yade_missing",
                "message": f"cannot import YADE ({precision}) from "
                           f"{YADE_PY.format(precision=precision)}: {exc}"}
    O = w.Omega()
    out = {"yade_version": str(yade.config.version),
           "precision_name": str(getattr(yade.config, "highPrecisionName", precision))}
    ids = build_scene(O, utils, w, Vector3, prob)
    R = float(prob["radius"])
    pos0 = read_positions(O, ids)
    ext_full = np.asarray(prob["forces"], dtype=float)
    free = ~np.asarray(prob["blocked"], dtype=bool)
    tol = float(prob["tolerance"])
    max_steps = int(prob["max_steps"])
    wall_cap = float(prob["wall_cap_s"])
    buckle = float(prob["buckle_threshold"])
    runaway = float(prob.get("runaway_threshold", np.inf))
    stages = max(1, int(prob.get("ramp_stages", 1)))
    stage_tol = max(float(prob.get("stage_tolerance", tol)), tol)
    kick = float(prob.get("perturbation_m", 0.0))
    kick_tol = float(prob.get("perturbation_tolerance", tol))
    growth_limit = float(prob.get("perturbation_growth_limit", 10.0))
    chunk = max(1, int(prob["chunk_steps"]))
    record = sorted((float(t) for t in np.atleast_1d(prob.get("record_tolerances", []))),
                    reverse=True)
    checkpoints = []  # (tolerance, steps, time, residual, positions)
    out.update(dt=float(O.dt), setup_time=time.monotonic() - t_start)

    index = np.full(max(ids) + 1, -1, dtype=np.int64)
    index[np.array(ids)] = np.arange(len(ids))
    state = dict(container_checked=False, residual=float("inf"), mean_force=0.0,
                 real_pairs=[], pos=pos0)
    history = []
    t0 = time.monotonic()

    def equilibrate(ext, target, keep_checkpoints):
        """Step until residual <= target; returns (status, reason, message)."""
        while True:
            n = min(chunk, max_steps - O.iter) if O.iter < max_steps else 0
            # O.step() in this thread: O.run(n, True) waits for its worker thread by polling
            # and costs a fixed ~40 ms per call (measured), more than 500 steps of a 9 x 9
            # scene.
            for _ in range(n):
                O.step()
            pos = read_positions(O, ids)
            state["pos"] = pos
            if not np.all(np.isfinite(pos)):
                return "crashed", "", f"positions became non-finite at step {O.iter}"
            net, mean_force, real_pairs = contact_state(O, index, ext)
            state.update(mean_force=mean_force, real_pairs=real_pairs)
            # Force scale: the mean contact force; without contacts the largest load (or 1 N).
            scale = mean_force if mean_force > 0 else (
                float(np.max(np.abs(ext), initial=0.0)) or 1.0)
            residual = float(np.max(np.abs(net[free]), initial=0.0)) / scale
            state["residual"] = residual
            max_u = float(np.max(np.linalg.norm(pos - pos0, axis=1), initial=0.0)) / R
            history.append((O.iter, residual, max_u))
            while keep_checkpoints and record and O.iter > 0 and residual <= record[0]:
                checkpoints.append((record.pop(0), O.iter, time.monotonic() - t0, residual,
                                    pos.copy()))
            # The force-container self-check costs as much as the residual itself: run it
            # at the first check and before accepting convergence.
            if O.iter > 0 and (not state["container_checked"] or residual <= target):
                state["container_checked"] = True
                bad = container_mismatch(O, ids, net, free, scale)
                if bad > CONTAINER_CHECK_RTOL:
                    return "crashed", "", (
                        f"YADE {out['precision_name']} force container disagrees with contact "
                        f"+ external forces by {bad:.2e} of the mean contact force: this build "
                        f"does not apply O.forces.setPermF loads; use precision 'double'")
            if max_u > runaway:
                return "buckled", "runaway", (
                    f"the packing ran away from the lattice: max |u|/R = {max_u:.3g} > "
                    f"{runaway:g} at step {O.iter}")
            if residual <= target and O.iter > 0:
                return "converged", "", f"residual {residual:.3e} <= {target:.1e}"
            if O.iter >= max_steps:
                return "not_converged", "step_cap", (
                    f"step cap {max_steps} reached with residual {residual:.3e} > {target:.1e}")
            # the cap counts from the worker's start: YADE's import and the scene set-up
            # (1-2 s, more on a loaded machine) come out of the same hard timeout
            if time.monotonic() - t_start > wall_cap:
                return "not_converged", "wall_cap", (
                    f"wall-time cap {wall_cap:.3g} s reached at step {O.iter} with residual "
                    f"{residual:.3e} > {target:.1e}")

    criterion, growth = "", float("nan")
    status, reason, message = "converged", "", ""
    final_steps = final_time = None
    kick_steps = 0
    for stage in range(1, stages + 1):
        fraction = stage / stages
        ext = fraction * ext_full
        if stages > 1:
            _set_loads(O, ids, ext_full, fraction, Vector3)
        final = stage == stages
        status, reason, message = equilibrate(ext, tol if final else stage_tol, final)
        if status != "converged":
            if stages > 1 and not final:
                message = f"load stage {stage}/{stages}: {message}"
            break
    if status == "buckled":
        criterion = reason
        reason = ""
    if status == "converged":
        pos = state["pos"]
        max_u = float(np.max(np.linalg.norm(pos - pos0, axis=1), initial=0.0)) / R
        if max_u > buckle:
            status, criterion = "buckled", "converged_off_lattice"
            message = (f"the full-load equilibrium left the lattice: max |u|/R = {max_u:.3g} > "
                       f"{buckle:g} (residual {state['residual']:.3e})")
        elif kick > 0:
            settled = pos.copy()
            kept = (state["residual"], state["mean_force"], state["real_pairs"], len(history),
                    int(O.iter), time.monotonic() - t0)
            _perturb(O, ids, free, kick, 20200131, Vector3)
            st2, why2, msg2 = equilibrate(ext_full, max(tol, kick_tol), False)
            kick_steps = int(O.iter) - kept[4]
            moved = state["pos"]
            growth = float(np.max(np.linalg.norm(moved - settled, axis=1), initial=0.0)) / kick
            max_u2 = float(np.max(np.linalg.norm(moved - pos0, axis=1), initial=0.0)) / R
            if st2 == "converged" and growth <= growth_limit:
                # came back: return the equilibrium as it was before the kick
                state["pos"] = settled
                state["residual"], state["mean_force"], state["real_pairs"] = kept[:3]
                del history[kept[3]:]
                final_steps, final_time = kept[4], kept[5]
            elif st2 == "converged" and max_u2 <= buckle:
                checkpoints.clear()   # they belong to the unstable state
                st3, why3, msg3 = equilibrate(ext_full, tol, False)   # to the full tolerance
                if st3 == "converged":
                    message = (f"the first full-load equilibrium was unstable: a kick of "
                               f"{kick:.2e} m grew {growth:.3g}-fold and the packing settled "
                               f"on another lattice equilibrium ({msg3})")
                else:
                    status, reason = st3, why3
                    criterion = why3 if st3 == "buckled" else ""
                    message = f"after the stability kick grew {growth:.3g}-fold: {msg3}"
            elif st2 in ("converged", "buckled") or growth > growth_limit:
                status, criterion = "buckled", "perturbation_grew"
                message = (f"the full-load equilibrium is unstable: a kick of {kick:.2e} m grew "
                           f"{growth:.3g}-fold; max |u|/R = {max_u2:.3g} ({msg2})")
                checkpoints.clear()
            else:
                status, reason = st2, why2
                message = f"after the stability kick: {msg2}"
    pos = state["pos"]
    extra, missing = contact_set_check(pos, prob["pairs"], state["real_pairs"], R)
    out.update(status=status, reason=reason if status == "not_converged" else "",
               message=message, positions=pos, residual=state["residual"],
               steps=int(O.iter) if final_steps is None else final_steps,
               wall_time=time.monotonic() - t0 if final_time is None else final_time,
               buckling_criterion=criterion, perturbation_growth=growth, ramp_stages=stages,
               perturbation_steps=kick_steps,
               perturbation_time=(time.monotonic() - t0 - final_time)
               if final_time is not None else float("nan"),
               history=np.array(history, dtype=float).reshape(-1, 3),
               mean_contact_force=state["mean_force"],
               max_disp_over_R=float(np.max(np.linalg.norm(pos - pos0, axis=1), initial=0.0)) / R,
               n_contacts=len(state["real_pairs"]), extra_contacts=extra, missing_contacts=missing,
               checkpoint_tolerance=np.array([c[0] for c in checkpoints], dtype=float),
               checkpoint_steps=np.array([c[1] for c in checkpoints], dtype=np.int64),
               checkpoint_time=np.array([c[2] for c in checkpoints], dtype=float),
               checkpoint_residual=np.array([c[3] for c in checkpoints], dtype=float),
               checkpoint_positions=np.array([c[4] for c in checkpoints],
                                             dtype=float).reshape(-1, len(ids), 3))
    return out


def write_output(path, out):
    """Write the output dict as .npz atomically (temp file + rename)."""
    tmp = path + ".tmp.npz"
    arrays = {k: np.asarray(v) for k, v in out.items()}
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def main(argv):
    if len(argv) not in (3, 4):
        sys.stderr.write("usage: yade_worker.py IN.npz OUT.npz [PRECISION]\n")
        return 2
    in_path, out_path = argv[1], argv[2]
    precision = argv[3] if len(argv) == 4 else "double"
    try:
        with np.load(in_path, allow_pickle=False) as data:
            prob = {k: data[k] for k in data.files}
        out = run(prob, precision)
    except Exception as exc:  # noqa: BLE001 - the worker must always report
        out = {"status": "crashed",
               "message": f"{type(exc).__name__}: {exc}",
               "traceback": traceback.format_exc()}
    write_output(out_path, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
