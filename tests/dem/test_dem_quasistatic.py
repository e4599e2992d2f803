"""The DEM's verdict on a load comes from where the packing ends, not from its dynamics.

dem_check ramps the load quasi-statically (DemSettings.ramp_stages increments, each settled
before the next), calls a packing buckled only from its end state (off the lattice at full
load, running away, or not recovering from a small kick) and records which criterion decided.
References are netmodel's equilibria of the same equations (converged to 1e-10 f(h0)) and
the load's mirror symmetry; none of the expected numbers comes from YADE's own output.
"""

import numpy as np
import pytest

from dem_check import yade_available
from dem_check.compare import dem_equilibrium
from dem_check.runner import INSTALL_HINT, DemSettings
from dem_check.scenes import Medium
from netmodel.mechanics import make_solver
from netmodel.mechanics.newton2d import potential_energy

needs_yade = pytest.mark.skipif(not yade_available("double"),
                                reason=f"YADE (double build) not installed; {INSTALL_HINT}")

A = 1e-6                      # m, half spacing = R
E = 1e8                       # Pa
P_LIQUID = -2 * 0.07 / 0.4e-6  # Pa, -2 gamma / r_bar
#: one branch of two converged solutions of the same equations: YADE's residual 1e-12 of
#: the mean contact force and netmodel's 1e-10 f(h0), over a tangent eigenvalue >= 7e-3 K0
#: here, move particles by <= ~1e-8 h0, i.e. ~1e-9 of max |u| (~10 h0): 1e-7 has margin,
#: and distinct branches are O(1) apart
SAME_STATE = 1e-7


def rel_max(u, ref):
    return float(np.max(np.linalg.norm(u - ref, axis=-1)) / np.max(np.linalg.norm(ref, axis=-1)))


def pitchfork():
    """3 x 3 pores, eps0 0.001, one liquid pore at the centre (see
    tests/mechanics/test_mechanics_newton2d.py): the symmetric state is an unstable
    stationary point; two mirror-image stable branches of equal energy sit beside it."""
    m = Medium(3, 3, A, A, E, 0.001)
    lattice = m.lattice()
    p = np.zeros((3, 3))
    p[1, 1] = P_LIQUID
    return m, lattice, p, lattice.pressure_forces(p)


@needs_yade
def test_a_sudden_load_without_a_kick_can_end_on_an_unstable_state():
    """The old procedure (whole load at once, no kick) lets the symmetric packing settle on
    the symmetric stationary point: an equilibrium, but not a stable one (newton_2d's
    tangent there is indefinite). This is why a converged DEM alone cannot decide."""
    m, lattice, p, forces = pitchfork()
    saddle = make_solver("newton_2d", lattice, branches="continue").solve(p)
    assert saddle.converged and not saddle.stable
    dem = dem_equilibrium(m, forces, "lattice", timeout_s=60,
                          settings=DemSettings(ramp_stages=1, perturbation=0.0))
    assert dem.status == "converged"
    assert rel_max(dem.displacement, saddle.displacement) <= SAME_STATE


@pytest.mark.parametrize("stages", [1, 10])
@needs_yade
def test_the_kick_and_the_ramp_end_on_a_stable_branch(stages):
    """With the stability kick (load at once) the unstable state does not survive: the kick
    grows (> 10 kicks) and the packing settles on a stable branch. With the quasi-static
    ramp it reaches a stable branch directly, and the kick comes back (<= 10 kicks).
    Either way the end state is a stable equilibrium of netmodel's equations (residual
    <= 1e-9 f(h0): YADE's 1e-12 of the mean contact force plus the lag of its forces
    behind its positions; tangent positive definite) and its energy is that of one of the
    branches newton_2d's search found (1e-9 relative: both are converged far below it)."""
    from netmodel.mechanics.newton2d import force_residual, min_eigenvalue, tangent_matrix
    m, lattice, p, forces = pitchfork()
    best = make_solver("newton_2d", lattice).solve(p)
    assert best.converged and best.stable and best.branches >= 2
    dem = dem_equilibrium(m, forces, "lattice", timeout_s=60,
                          settings=DemSettings(ramp_stages=stages))
    run = dem.runs["lattice"]
    assert dem.status == "converged", dem.message
    assert run.ramp_stages == stages and run.buckling_criterion == ""
    if stages == 1:
        assert run.perturbation_growth > DemSettings().perturbation_growth_limit
    else:
        assert run.perturbation_growth <= DemSettings().perturbation_growth_limit
    u = dem.displacement
    residual = np.max(np.abs(force_residual(lattice, u, forces)[lattice.free_dof_mask]))
    assert residual / lattice.initial_contact_force <= 1e-9
    assert min_eigenvalue(tangent_matrix(lattice, u)) > 0
    energy = potential_energy(lattice, u, forces)
    assert min(abs(energy - e) for e in best.branch_energies) <= 1e-9 * abs(energy)


@needs_yade
def test_unstable_lattice_is_buckled_by_a_named_criterion():
    """12 x 12 at eps0 0.05 is past the stability limit (spec §4: -0.07 K): ramped, the
    packing still leaves the lattice, and the result says which test decided."""
    from dem_check.scenes import synthetic_load
    m = Medium(12, 12, A, A, E, 0.05)
    lattice = m.lattice()
    p = synthetic_load(m, "finger", scale=0.03).pressure
    dem = dem_equilibrium(m, lattice.pressure_forces(p), "lattice", timeout_s=60)
    run = dem.runs["lattice"]
    assert dem.status == "buckled", dem.message
    assert run.buckling_criterion in ("converged_off_lattice", "runaway", "perturbation_grew")
    assert run.buckling_criterion in dem.message or "ran away" in dem.message \
        or "left the lattice" in dem.message or "unstable" in dem.message
    assert dem.attrs()["buckling_criterion"] == run.buckling_criterion


@pytest.fixture(scope="module")
def eps0_0001_load():
    """The load of the stability study's eps0 = 0.001 case: the breakthrough pressures of
    its paper drying run (12 x 12 pores, 12 BL rows, lambda 0.1, seed 0)."""
    import netmodel
    from validation.stability import study_cases
    case = {c.name: c for c in study_cases()}["eps0_0.001_paper"]
    result = netmodel.run(netmodel.Scene.load(overrides=list(case.sets)))
    m = Medium(12, 12, A, A, E, 0.001)
    return m, m.lattice(), np.array(result.snapshot("breakthrough").pressure)


@needs_yade
def test_stability_case_eps0_0001_has_two_stable_branches_and_the_path_picks_one(
        eps0_0001_load):
    """Two stable equilibria under one load: newton_2d's search finds both and keeps the
    lower energy; YADE reaches the lower one when the load is applied at once and the other
    (newton_2d's quasi-static continuation, the higher energy) when it is ramped. Each DEM
    state is one of newton_2d's branches to SAME_STATE and recovers from the kick."""
    m, lattice, p = eps0_0001_load
    forces = lattice.pressure_forces(p)
    lowest = make_solver("newton_2d", lattice).solve(p)
    continued = make_solver("newton_2d", lattice, branches="continue").solve(p)
    for r in (lowest, continued):
        assert r.converged and r.stable
    assert lowest.branches == 2 and lowest.branch_switched
    assert lowest.energy < continued.energy
    assert lowest.other_branch_energy == pytest.approx(continued.energy, rel=1e-9, abs=0)
    assert rel_max(lowest.displacement, continued.displacement) > 0.5   # distinct branches
    at_once = dem_equilibrium(m, forces, "lattice", timeout_s=120,
                              settings=DemSettings(ramp_stages=1))
    ramped = dem_equilibrium(m, forces, "lattice", timeout_s=120)
    for dem, branch in ((at_once, lowest), (ramped, continued)):
        assert dem.status == "converged", dem.message
        assert dem.runs["lattice"].perturbation_growth <= DemSettings().perturbation_growth_limit
        assert rel_max(dem.displacement, branch.displacement) <= SAME_STATE
