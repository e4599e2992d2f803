"""YADE reproduces the model's Hertz law and the exact isolated-chain equilibrium."""

import numpy as np
import pytest
from scipy.optimize import brentq

from dem_check import DemProblem, chain_problems, run_dem, yade_available
from dem_check.runner import INSTALL_HINT

# Skip cleanly where YADE is absent (CI installs it, so these tests run there).
needs_yade = pytest.mark.skipif(not yade_available("double"),
                                reason=f"YADE (double build) not installed; {INSTALL_HINT}")

R = A = 1e-6  # m
E = 1e8  # Pa
HERTZ_C = (4.0 / 3.0) * np.sqrt(R / 2.0) * E  # f = C h^{3/2}


def pair_problem(force: float, h_start: float) -> DemProblem:
    """Particle 0 fixed, particle 1 free along x only, pushed toward 0 by ``force`` (N)."""
    pos = np.array([[0.0, 0.0], [2 * R - h_start, 0.0]])
    blocked = np.array([[True, True], [False, True]])
    forces = np.array([[0.0, 0.0], [-force, 0.0]])
    return DemProblem(nx=1, ny=0, kind="custom", radius=R, young=E, positions=pos,
                      reference=pos.copy(), grid_index=np.array([[0, 0], [0, 1]]),
                      blocked=blocked, forces=forces, pairs=np.array([[0, 1]]), h0=h_start)


@needs_yade
def test_hertz_pair_matches_model_law():
    # Tolerance: YADE stops at a residual <= 1e-14 (force relative), the overlap is then
    # exact to ~1e-14 (h ~ f^{2/3}) plus ~5e-15 of position rounding in double; 1e-12 leaves
    # a wide margin while still failing for any wrong modulus or radius convention.
    force = 1.0e-6  # N
    h_exact = (force / HERTZ_C) ** (2.0 / 3.0)
    res = run_dem(pair_problem(force, h_start=0.1 * R), tolerance=1e-14, timeout_s=60)
    h_dem = res.overlap_horizontal[0, 0]
    assert res.status == "converged"
    assert abs(h_dem - h_exact) / h_exact < 1e-12
    assert abs(HERTZ_C * h_dem ** 1.5 - force) / force < 1e-12


def exact_chain(loads: np.ndarray, h0: float) -> np.ndarray:
    """Exact Hertz chain: particles 0..m, ends fixed, interior loads along the chain (N).

    Bond b joins particles b and b+1; its compression force is f_b = f_0 + sum_{k=1..b} F_k
    (equilibrium of each interior particle), and f_0 is set by the fixed length: the sum of
    overlaps equals m h0. Returns the displacements u_k = sum_{b<k} (h0 - h_b) (m).
    """
    m = len(loads) - 1
    cumulative = np.concatenate([[0.0], np.cumsum(loads[1:m])])  # C_b, b = 0..m-1

    def overlaps(f0):
        return (np.maximum(f0 + cumulative, 0.0) / HERTZ_C) ** (2.0 / 3.0)

    lo = -cumulative.min()  # every bond just closed at this f0
    hi = lo + HERTZ_C * (m * h0) ** 1.5  # one bond alone would take all the length
    f0 = brentq(lambda f: overlaps(f).sum() - m * h0, lo, hi, xtol=1e-300, rtol=1e-15,
                maxiter=500)
    h = overlaps(f0)
    assert np.all(h > 0), "test loads must keep every bond closed"
    return np.concatenate([[0.0], np.cumsum(h0 - h)])


@pytest.mark.parametrize("direction", ["x", "y"])
@needs_yade
def test_isolated_chains_match_exact_solution(direction):
    # Tolerance: a residual <= 1e-12 of the mean bond force (3e-6 N) leaves force errors
    # of ~3e-18 N, i.e. displacement errors ~1e-19 m against displacements ~1e-9 m; 1e-8
    # relative is far above that and far below any modelling error.
    nx, ny, eps0 = 8, 3, 0.05
    rng = np.random.default_rng(7)
    forces = rng.uniform(-1.0, 1.0, size=(ny + 1, nx + 1, 2)) * 2e-7  # N, up to ~7 % of the preload
    problem = chain_problems(nx, ny, A, R, E, eps0, forces, direction=direction)
    res = run_dem(problem, tolerance=1e-12, timeout_s=60)
    assert res.status == "converged"
    h0 = problem.h0
    if direction == "x":
        exact = np.array([exact_chain(forces[J, :, 0], h0) for J in range(ny + 1)])
        dem = res.displacement[..., 0]
        assert np.all(res.displacement[..., 1] == 0)
        assert np.all(np.isnan(res.overlap_vertical))
    else:
        exact = np.array([exact_chain(forces[:, I, 1], h0) for I in range(nx + 1)]).T
        dem = res.displacement[..., 1]
        assert np.all(res.displacement[..., 0] == 0)
        assert np.all(np.isnan(res.overlap_horizontal))
    scale = np.max(np.abs(exact))
    assert np.max(np.abs(dem - exact)) / scale < 1e-8
    assert res.extra_contacts.size == 0 and res.missing_contacts.size == 0
