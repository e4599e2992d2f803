"""Vapour diffusion: the condensed boundary layer against a brute-force grid solve, and the
initial drying rate against a 1-D series-resistance estimate."""

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from netmodel.drying import DryingModel
from netmodel.network import Network
from netmodel.scene import resolve_scene
from netmodel.vapour import VapourSolver, find_menisci

from conftest import small_scene


def brute_force_psi(liquid, r_v, r_h, a, rows, c):
    """Assemble every air pore and every BL cell cell-by-cell (no condensation)."""
    ny, nx = liquid.shape
    nodes = {}
    for j in range(ny):
        for i in range(nx):
            if not liquid[j, i]:
                nodes[("p", i, j)] = len(nodes)
    for b in range(rows):
        for i in range(nx):
            nodes[("b", i, b)] = len(nodes)
    n = len(nodes)
    A = np.zeros((n, n))
    rhs = np.zeros(n)

    def link(u, v, g):
        A[u, u] += g; A[v, v] += g; A[u, v] -= g; A[v, u] -= g

    g_bl = c * 4 * a * a / (2 * a)
    for b in range(rows):
        for i in range(nx):
            u = nodes[("b", i, b)]
            if i + 1 < nx:
                link(u, nodes[("b", i + 1, b)], g_bl)
            if b + 1 < rows:
                link(u, nodes[("b", i, b + 1)], g_bl)
            else:
                A[u, u] += c * 4 * a * a / a
                rhs[u] += c * 4 * a * a / a
    for i in range(nx):
        bl = nodes[("b", i, 0)]
        g_top = c * math.pi * r_v[0, i] ** 2
        if liquid[0, i]:
            A[bl, bl] += g_top / a
        else:
            link(nodes[("p", i, 0)], bl, g_top / (2 * a))
    for j in range(ny):
        for i in range(nx):
            for (i2, j2, r) in ((i, j + 1, r_v[j + 1, i] if j + 1 < ny else None),
                                (i + 1, j, r_h[j, i] if i + 1 < nx else None)):
                if r is None:
                    continue
                l1, l2 = liquid[j, i], liquid[j2, i2]
                g = c * math.pi * r * r
                if not l1 and not l2:
                    link(nodes[("p", i, j)], nodes[("p", i2, j2)], g / (2 * a))
                elif l1 != l2:
                    air = ("p", i, j) if not l1 else ("p", i2, j2)
                    A[nodes[air], nodes[air]] += g / a
    psi = np.linalg.solve(A, rhs)
    pores = np.zeros((ny, nx))
    for (kind, i, j), k in nodes.items():
        if kind == "p":
            pores[j, i] = psi[k]
    return pores, np.array([psi[nodes[("b", i, 0)]] for i in range(nx)])


def test_condensed_boundary_layer_matches_full_grid():
    # Both are direct solves of the same linear system; they differ only by rounding,
    # amplified by the condition number of a ~100-node Laplacian: 1e-10 is ample.
    rng = np.random.default_rng(1)
    for nx, ny, rows in ((1, 3, 1), (5, 4, 3), (7, 6, 9)):
        net = Network(nx, ny, 2e-6, rows)
        r_v = rng.uniform(0.3e-6, 0.5e-6, (ny, nx))
        r_h = rng.uniform(0.3e-6, 0.5e-6, (ny, max(nx - 1, 0)))
        liquid = np.ones((ny, nx), bool)
        liquid[0, 0] = False
        if ny > 2 and nx > 2:
            liquid[1, 0] = liquid[1, 1] = liquid[0, 2] = False
        c = 0.0279 * 2.07e-5
        solver = VapourSolver(net, c)
        key_v, key_h = net.throat_keys()
        m = find_menisci(liquid, r_v, r_h, key_v, key_h)
        psi, psi_bl = solver.solve(liquid, r_v, r_h, m)
        ref, ref_bl = brute_force_psi(liquid, r_v, r_h, net.a, rows, c)
        np.testing.assert_allclose(psi_bl, ref_bl, rtol=1e-10)
        np.testing.assert_allclose(psi, ref, rtol=1e-10, atol=1e-14)


def test_initial_rate_against_series_resistance():
    """e~(0), saturated 100 x 100 medium, 100 BL rows (the paper's default scene)."""
    scene = resolve_scene()
    model = DryingModel(scene)
    m, owner = model.menisci()
    e_nd = model.rate_nd(model.rates(m, owner))
    # 1-D estimate: every column is a series of the top meniscus (pi r^2, length a) and a
    # BL column (4a^2, length delta - a from the first BL cell centre to the edge).
    a = scene["network"]["lattice_spacing"] / 2
    delta = scene["boundary_layer"]["rows"] * 2 * a
    c = scene["fluid"]["saturated_vapour_density"] * scene["fluid"]["vapour_diffusivity"]
    r_top = model.throat_radius_initial_vertical[0]
    resistance = a / (c * np.pi * r_top**2) + (delta - a) / (c * 4 * a * a)
    rho_l = scene["fluid"]["liquid_density"]
    e = np.sum(1 / resistance) / rho_l / (len(r_top) * 4 * a * a)
    e0 = c / rho_l / delta
    estimate = e / e0
    assert abs(e_nd - estimate) <= 0.01 * estimate, (e_nd, estimate)
    # spec §2 check value for this scene
    assert abs(e_nd - 0.966) < 0.005
