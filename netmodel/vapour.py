"""Quasi-static vapour diffusion through the air pores and the boundary layer (Eqs. 1-2).

Unknown: psi = 1 - phi (phi = rho_v / rho_v_sat), so psi = 0 on every meniscus and
psi = 1 at the outer edge of the boundary layer; the evaporation rate of a meniscus is
then g psi with no cancellation. Mass balance in every air cell: sum_j g_ij (psi_j - psi_i) = 0
with g_ij = rho_v_sat D A_ij / l_ij (kg/s per unit of psi):

============================  ==============  =========================
link                          A_ij            l_ij
============================  ==============  =========================
air pore - air pore           pi r^2          2a
meniscus - air pore / BL      pi r^2          a
BL cell - BL cell             4 a^2           2a
top air pore - BL cell        pi r^2          2a
last BL row - outer edge      4 a^2           a
============================  ==============  =========================

The boundary layer never changes, so it is condensed once onto its first row (the
cells touching the top throats): ``bl_schur`` returns the exact Schur complement, built
from the Neumann cosine modes of the rectangular BL grid, in O(nx * rows + nx^2).
Per event only the medium's air pores and those nx cells are solved for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .network import Network


@dataclass
class Menisci:
    """Every liquid-air interface throat of a pattern (arrays of equal length)."""

    liquid_pore: np.ndarray  #: flat index of the liquid pore behind the meniscus
    air_pore: np.ndarray  #: flat index of the air pore in front, or -1 for a BL cell
    bl_column: np.ndarray  #: BL column in front (top-face throats), or -1
    radius: np.ndarray  #: throat radius, m
    key: np.ndarray  #: tie-break key of the throat (smaller wins), see Network.throat_keys

    def __len__(self) -> int:
        return len(self.radius)


def find_menisci(liquid, r_v, r_h, key_v, key_h) -> Menisci:
    """All interface throats of the occupancy ``liquid`` (ny, nx, bool)."""
    ny, nx = liquid.shape
    flat = np.arange(ny * nx).reshape(ny, nx)
    parts = []

    def add(mask, lp, ap, bl, r, k):
        parts.append((lp[mask], ap[mask], bl[mask], r[mask], k[mask]))

    neg = np.full((ny, nx), -1)
    cols = np.broadcast_to(np.arange(nx), (ny, nx))
    # top face: liquid pore (i, 0) meets BL cell i
    add(liquid[0], flat[0], neg[0], cols[0], r_v[0], key_v[0])
    if ny > 1:
        below, above = liquid[1:], liquid[:-1]
        add(below & ~above, flat[1:], flat[:-1], neg[1:], r_v[1:], key_v[1:])
        add(~below & above, flat[:-1], flat[1:], neg[1:], r_v[1:], key_v[1:])
    if nx > 1:
        left, right = liquid[:, :-1], liquid[:, 1:]
        neg_h = neg[:, 1:]
        add(left & ~right, flat[:, :-1], flat[:, 1:], neg_h, r_h, key_h)
        add(~left & right, flat[:, 1:], flat[:, :-1], neg_h, r_h, key_h)
    lp, ap, bl, r, k = (np.concatenate(x) for x in zip(*parts))
    return Menisci(lp, ap, bl, r, k)


def bl_schur(nx: int, rows: int, g_cell: float, g_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact condensation of the boundary layer onto its first row.

    The BL is an nx x rows grid of cells with link conductance ``g_cell`` (kg/s) between
    neighbours, no flux through its sides and ``g_edge`` from each last-row cell to the
    outer edge where psi = 1. Eliminating rows 1..rows-1 leaves, for the first-row values
    psi_b, the balance ``S @ psi_b = q + (inflow from the top throats)``. Returns (S, q).

    Lateral Neumann modes v_k(i) = cos(pi k (i + 1/2) / nx) diagonalise the x-coupling
    with eigenvalue mu_k = 2 g (1 - cos(pi k / nx)); each mode is a tridiagonal chain
    in depth, condensed by a backward (Thomas) sweep. Only mode 0 carries the edge load.
    """
    k = np.arange(nx)
    mu = 2.0 * g_cell * (1.0 - np.cos(np.pi * k / nx))
    # backward elimination from the last row to row 0, all modes at once
    d = mu + g_edge + (g_cell if rows > 1 else 0.0)
    q = np.zeros(nx)
    q[0] = g_edge
    for b in range(rows - 2, -1, -1):
        diag = mu + g_cell + (g_cell if b >= 1 else 0.0)
        q = g_cell * q / d
        d = diag - g_cell**2 / d
    i = np.arange(nx)
    modes = np.cos(np.pi * np.outer(i + 0.5, k) / nx)
    modes /= np.linalg.norm(modes, axis=0)
    schur = (modes * d) @ modes.T
    # the edge load g_edge * ones is sqrt(nx) times mode 0 (= ones / sqrt(nx))
    rhs = np.full(nx, q[0])
    return schur, rhs


class VapourSolver:
    """Solves psi on the air pores and the first BL row for a given pattern.

    ``prefactor`` = rho_v_sat * D (kg/(m s)); conductances are prefactor * A / l.
    """

    def __init__(self, network: Network, prefactor: float):
        self.network = network
        self.prefactor = prefactor
        a = network.a
        g_cell = prefactor * 4 * a * a / (2 * a)
        g_edge = prefactor * 4 * a * a / a
        self.bl_matrix, self.bl_rhs = bl_schur(network.nx, network.bl_rows, g_cell, g_edge)
        nx = network.nx
        bi, bj = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        self._bl_rows_idx, self._bl_cols_idx = bi.ravel(), bj.ravel()
        self._bl_vals = self.bl_matrix.ravel()

    def throat_conductance(self, radius, length):
        """g = rho_v_sat D pi r^2 / l (kg/s per unit psi)."""
        return self.prefactor * np.pi * radius * radius / length

    def solve(self, liquid, r_v, r_h, menisci: Menisci):
        """Return (psi on pores (ny, nx), 0 at liquid pores; psi on the first BL row (nx,))."""
        net = self.network
        ny, nx, a = net.ny, net.nx, net.a
        air = ~liquid
        n_air = int(air.sum())
        node = np.full(ny * nx, -1, dtype=np.int64)
        node[air.ravel()] = np.arange(n_air)
        n = n_air + nx
        bl_node = n_air + np.arange(nx)

        rows = [self._bl_rows_idx + n_air]
        cols = [self._bl_cols_idx + n_air]
        vals = [self._bl_vals]
        diag = np.zeros(n)

        def link(u, v, g):
            rows.extend((u, v))
            cols.extend((v, u))
            vals.extend((-g, -g))
            np.add.at(diag, u, g)
            np.add.at(diag, v, g)

        flat = np.arange(ny * nx).reshape(ny, nx)
        g2a_v = self.throat_conductance(r_v, 2 * a)
        # top throats of air pores join BL cells
        top_air = air[0]
        link(node[flat[0][top_air]], bl_node[top_air], g2a_v[0][top_air])
        if ny > 1:
            both = air[1:] & air[:-1]
            link(node[flat[1:][both]], node[flat[:-1][both]], g2a_v[1:][both])
        if nx > 1:
            both = air[:, 1:] & air[:, :-1]
            g2a_h = self.throat_conductance(r_h, 2 * a)
            link(node[flat[:, 1:][both]], node[flat[:, :-1][both]], g2a_h[both])
        # menisci: psi = 0 on the liquid side, conductance with l = a
        g_m = self.throat_conductance(menisci.radius, a)
        front = np.where(menisci.bl_column >= 0, bl_node[menisci.bl_column], node[menisci.air_pore])
        np.add.at(diag, front, g_m)

        rows.append(np.arange(n))
        cols.append(np.arange(n))
        vals.append(diag)
        matrix = sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
        rhs = np.zeros(n)
        rhs[n_air:] = self.bl_rhs
        psi = spla.splu(matrix, permc_spec="MMD_AT_PLUS_A").solve(rhs)
        psi_pores = np.zeros(ny * nx)
        psi_pores[air.ravel()] = psi[:n_air]
        return psi_pores.reshape(ny, nx), psi[n_air:]

    def meniscus_rates(self, menisci: Menisci, psi_pores, psi_bl, liquid_density):
        """Evaporation rate of every meniscus, g_m psi_front / rho_l (m^3/s), clamped >= 0."""
        g_m = self.throat_conductance(menisci.radius, self.network.a)
        front = np.where(
            menisci.bl_column >= 0,
            psi_bl[np.maximum(menisci.bl_column, 0)],
            psi_pores.ravel()[np.maximum(menisci.air_pore, 0)],
        )
        return np.maximum(g_m * front, 0.0) / liquid_density
