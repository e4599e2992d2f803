# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""Compiled per-event loops of the engine (optional; built by ``pip install``).

Stage (ii) of an event is a few dozen NumPy calls on arrays of a few hundred to a few
thousand menisci and clusters, and stage (iii) a few dozen Python-level steps on the <= 4
throats of the emptied pore, each paying its own call; these loops do the same arithmetic
in one pass each: the rigid runs' critical deficits, the next event and the invasion
throat (stage ii), the interface's and the vapour update's change when a pore empties
(stage iii), and the low-rank vapour update's bookkeeping and the cluster rates (stage
i). They compute what the NumPy rules they stand for compute, operation by operation and
in the same order (no contraction into fused multiply-adds: the module is built with
``-ffp-contract=off``), so the engine gives the same numbers bit for bit with or without
them (tested; where the module is not built, :mod:`netmodel.compiled` holds None and the
engine runs the NumPy rules).
"""

import numpy as np

from libc.math cimport sqrt
from libc.stdint cimport int32_t, int64_t, uint8_t

cdef double INF = float("inf")


def critical_deficits(const int64_t[::1] owner, const double[::1] radius,
                      const int64_t[::1] throat, const double[::1] throat_radius4,
                      const int64_t[::1] n_pores, const uint8_t[::1] alive,
                      double pore_volume, double pi_6, double[::1] out):
    """:func:`netmodel.clusters.critical_deficits` of menisci with owners ``owner``, radii
    ``radius`` (m) in throats ``throat`` whose r^4 is ``throat_radius4`` (m^4, per
    throat): V*_c (m^3) per cluster id into ``out``; ``pi_6`` = np.pi / 6. Per meniscus
    meniscus_volume(2 / rmax, r) as :mod:`netmodel.meniscus` evaluates it, summed per
    cluster in meniscus order (as np.bincount does)."""
    cdef Py_ssize_t k, c, n = owner.shape[0], n_ids = n_pores.shape[0]
    cdef double r, x, cap, s, one_s
    cdef double[::1] rmax = np.zeros(n_ids)  # the largest meniscus radius per id
    for k in range(n):
        if radius[k] > rmax[owner[k]]:
            rmax[owner[k]] = radius[k]
    for c in range(n_ids):
        out[c] = 0.0
    for k in range(n):
        r = radius[k]
        x = (2.0 / rmax[owner[k]]) * r / 2.0
        if x < 0.0:  # np.maximum / np.minimum, which keep a nan
            x = 0.0
        if x > 1.0:
            x = 1.0
        cap = 2.0 * x / r
        s = sqrt((1.0 - x) * (1.0 + x))
        one_s = 1.0 + s
        out[owner[k]] += pi_6 * cap * throat_radius4[throat[k]] * (2.0 + s) / (one_s * one_s)
    for c in range(n_ids):
        if not alive[c]:
            out[c] = INF
        elif n_pores[c] == 1:
            out[c] = pore_volume
        elif n_pores[c] * pore_volume < out[c]:
            out[c] = n_pores[c] * pore_volume


def next_event(const uint8_t[::1] alive, const double[::1] deficit,
               const double[::1] threshold, const double[::1] q, double critical_factor):
    """(burst, c_next, dt): whether any live cluster is at its threshold (deficit >=
    threshold * critical_factor, :func:`netmodel.drying.critical_clusters`), else the
    cluster that reaches its threshold first at rates ``q`` (m^3/s) and the time (s) until
    then (:func:`netmodel.drying.time_to_thresholds` and its first minimum; inf when no
    cluster evaporates)."""
    cdef Py_ssize_t c, n = alive.shape[0], best = 0
    cdef double tau, dt = INF
    for c in range(n):
        if alive[c] and deficit[c] >= threshold[c] * critical_factor:
            return True, -1, 0.0
    for c in range(n):
        if alive[c] and q[c] > 0:
            tau = (threshold[c] - deficit[c]) / q[c]
            if tau < dt:
                dt, best = tau, c
    return False, best, dt


def invasion_pore(const uint8_t[::1] alive, const double[::1] deficit,
                  const double[::1] threshold, double critical_factor, Py_ssize_t forced,
                  const int64_t[::1] owner, const double[::1] radius,
                  const int64_t[::1] key, const int64_t[::1] liquid_pore):
    """(c, pore) when exactly one cluster is critical (``forced``, if >= 0, counts as
    critical): that cluster and the liquid pore behind its largest meniscus (tie: the
    smallest key), as :meth:`netmodel.drying.DryingModel.advance` picks it; (-1, -1)
    when several are (or none has a meniscus), for the general rule."""
    cdef Py_ssize_t c, k, n = alive.shape[0], found = -1, best = -1
    cdef double r_best = -INF
    for c in range(n):
        if c == forced or (alive[c] and deficit[c] >= threshold[c] * critical_factor):
            if found >= 0:
                return -1, -1
            found = c
    if found < 0:
        return -1, -1
    for k in range(owner.shape[0]):
        if owner[k] == found and (radius[k] > r_best or (
                best >= 0 and radius[k] == r_best and key[k] < key[best])):
            r_best, best = radius[k], k
    if best < 0:
        return -1, -1
    return found, liquid_pore[best]


def interface_empty(Py_ssize_t pore, const uint8_t[::1] liquid,
                    const int64_t[:, ::1] pore_throat, const int64_t[:, ::1] pore_other,
                    int64_t[::1] slot, int64_t[::1] throat, int64_t[::1] liquid_pore,
                    int64_t[::1] air_pore, int64_t[::1] bl_column, Py_ssize_t count,
                    int64_t bl_code, int64_t wall_code):
    """:meth:`netmodel.interface.Interface.empty` on its arrays: pore ``pore`` just emptied
    (``liquid`` says so already); its menisci to air and the BL go (swapped with the
    last), its throats to liquid neighbours become menisci, throat by throat in the
    pore's order. The arrays must have room for 4 more; returns the new count."""
    cdef Py_ssize_t j, t, o, k, last
    if throat.shape[0] < count + 4:
        raise ValueError("the interface arrays need room for 4 more menisci")
    for j in range(4):
        t = pore_throat[pore, j]
        o = pore_other[pore, j]
        if t < 0 or o == wall_code:
            continue
        if o == bl_code or not liquid[o]:
            k, last = slot[t], count - 1
            if k != last:
                throat[k] = throat[last]
                liquid_pore[k] = liquid_pore[last]
                air_pore[k] = air_pore[last]
                bl_column[k] = bl_column[last]
                slot[throat[k]] = k
            slot[t] = -1
            count = last
        else:
            throat[count], liquid_pore[count] = t, o
            air_pore[count], bl_column[count] = pore, -1
            slot[t] = count
            count += 1
    return count


def air_neighbours(Py_ssize_t pore, const int64_t[::1] throats, const int64_t[::1] t_u,
                   const int64_t[::1] t_w, const uint8_t[::1] air, int64_t[::1] others):
    """The other ends of ``throats`` (a pore's, in its order) that are air, into
    ``others`` (room for each throat); returns how many."""
    cdef Py_ssize_t j, o, n = 0
    if others.shape[0] < throats.shape[0]:
        raise ValueError("air_neighbours needs room for every throat")
    for j in range(throats.shape[0]):
        o = t_w[throats[j]] if t_u[throats[j]] == pore else t_u[throats[j]]
        if air[o]:
            others[n] = o
            n += 1
    return n


cdef Py_ssize_t _diagonal(int64_t[::1] rows, int64_t[::1] cols, double[::1] values,
                          Py_ssize_t n, int64_t* nodes, double* terms, Py_ssize_t count):
    """Write ``count`` diagonal entries (nodes[j], nodes[j], terms[j]) from place ``n``."""
    cdef Py_ssize_t j
    for j in range(count):
        rows[n], cols[n], values[n] = nodes[j], nodes[j], terms[j]
        n += 1
    return n


def emptied_change(Py_ssize_t pore, const int64_t[::1] throats, const int64_t[::1] t_u,
                   const int64_t[::1] t_w, const double[::1] radius, const uint8_t[::1] air,
                   double scale, double two_a, double liquid_diagonal, int64_t[::1] rows,
                   int64_t[::1] cols, double[::1] values):
    """The vapour update's change of A when liquid pore ``pore`` empties
    (:meth:`netmodel.vapour.IncrementalVapour._emptied_change`: entries in its order, each
    throat's conductance g = scale r^2 / two_a as _link_conductance computes it) into
    ``rows``, ``cols``, ``values`` (room for 5 per throat and the liquid row); ``air``
    says the pore is air already. Returns the number of entries."""
    cdef Py_ssize_t j, t, u, w, n = 0, n_link = 0, n_au = 0, n_aw = 0, n_bu = 0, n_bw = 0
    cdef int64_t link_u[4]
    cdef int64_t link_w[4]
    cdef int64_t after_u[4]
    cdef int64_t after_w[4]
    cdef int64_t before_u[4]
    cdef int64_t before_w[4]
    cdef double link_g[4]
    cdef double after_ug[4]
    cdef double after_wg[4]
    cdef double before_ug[4]
    cdef double before_wg[4]
    cdef double g, r
    if throats.shape[0] > 4 or min(rows.shape[0], cols.shape[0], values.shape[0]) < \
            5 * throats.shape[0] + 1:
        raise ValueError("emptied_change takes <= 4 throats and room for 5 entries each + 1")
    for j in range(throats.shape[0]):
        t = throats[j]
        u, w = t_u[t], t_w[t]
        r = radius[t]
        g = scale * (r * r) / two_a
        if air[u] and air[w]:
            link_u[n_link], link_w[n_link], link_g[n_link] = u, w, g
            n_link += 1
        elif air[u]:
            after_u[n_au], after_ug[n_au] = u, 2.0 * g
            n_au += 1
        elif air[w]:
            after_w[n_aw], after_wg[n_aw] = w, 2.0 * g
            n_aw += 1
        if u != pore and air[u]:
            before_u[n_bu], before_ug[n_bu] = u, -(2.0 * g)
            n_bu += 1
        if w != pore and air[w]:
            before_w[n_bw], before_wg[n_bw] = w, -(2.0 * g)
            n_bw += 1
    for j in range(n_link):  # link: (u, u, g), (w, w, g), (u, w, -g), (w, u, -g) blocks
        rows[n], cols[n], values[n] = link_u[j], link_u[j], link_g[j]
        rows[n + n_link], cols[n + n_link], values[n + n_link] = link_w[j], link_w[j], link_g[j]
        rows[n + 2 * n_link], cols[n + 2 * n_link] = link_u[j], link_w[j]
        values[n + 2 * n_link] = -link_g[j]
        rows[n + 3 * n_link], cols[n + 3 * n_link] = link_w[j], link_u[j]
        values[n + 3 * n_link] = -link_g[j]
        n += 1
    n = _diagonal(rows, cols, values, 4 * n_link, after_u, after_ug, n_au)
    n = _diagonal(rows, cols, values, n, after_w, after_wg, n_aw)
    n = _diagonal(rows, cols, values, n, before_u, before_ug, n_bu)
    n = _diagonal(rows, cols, values, n, before_w, before_wg, n_bw)
    rows[n], cols[n], values[n] = pore, pore, -liquid_diagonal
    return n + 1


def add_changes(double[:, ::1] d, const int64_t[::1] position, const int64_t[::1] rows,
                const int64_t[::1] cols, const double[::1] values):
    """D[position[row], position[col]] += value, entry by entry in order (np.add.at)."""
    cdef Py_ssize_t k
    for k in range(rows.shape[0]):
        d[position[rows[k]], position[cols[k]]] += values[k]


def psi_at(const int64_t[::1] nodes, const double[::1] psi0, const int64_t[::1] front_pos,
           const double[::1] front_correction, const int64_t[::1] position,
           const int64_t[::1] s_row, const double[::1] z, double liquid_diagonal,
           double[::1] out):
    """psi at ``nodes`` from the low-rank update, as IncrementalVapour.psi assembles it:
    psi0 minus the correction, which is ``front_correction`` at A0's fronts (``front_pos``:
    their place, -1 elsewhere; empty when no unknown of S was air in A0), z_j /
    liquid_diagonal at the unknowns of S that were liquid rows (``s_row`` -1), 0
    elsewhere."""
    cdef Py_ssize_t k, node, p
    cdef double correction
    for k in range(nodes.shape[0]):
        node = nodes[k]
        correction = 0.0
        if front_pos[node] >= 0 and front_correction.shape[0] > 0:
            correction = front_correction[front_pos[node]]
        else:
            p = position[node]
            if p >= 0 and s_row[p] < 0:
                correction = z[p] / liquid_diagonal
        out[k] = psi0[node] - correction


def cluster_rates(const double[::1] radius, const double[::1] psi, const int64_t[::1] owner,
                  double scale, double a, double liquid_density, double[::1] out):
    """Q_c (m^3/s) per cluster id into ``out`` (zeros on entry): each meniscus's rate
    max(g_m psi, 0) / rho_l with g_m = scale r r / a (:func:`netmodel.vapour.meniscus_rates`,
    ``scale`` = rho_v_sat D pi), summed per cluster in meniscus order (np.bincount)."""
    cdef Py_ssize_t k
    cdef double rate
    for k in range(radius.shape[0]):
        rate = scale * radius[k] * radius[k] / a * psi[k]
        if rate < 0.0:  # np.maximum(rate, 0.0), which keeps a nan
            rate = 0.0
        out[owner[k]] += rate / liquid_density


def fill_update(const int64_t[::1] new, const uint8_t[::1] base_air,
                const int64_t[::1] compact, list solutions, Py_ssize_t k,
                int64_t[::1] s_row, double[:, ::1] g, double[:, ::1] wf,
                const int64_t[::1] front_row, Py_ssize_t n_wf, double inverse_diagonal,
                int64_t[::1] s_air):
    """IncrementalVapour._touch's bookkeeping after its solves: unknowns ``new`` join S
    at positions k, k + 1, ...; for one that was air in A0 (the next of ``solutions``, its
    A0^-1 e_row over the factor's rows) its row in the factor, its column and row of G
    and its row of W at A0's fronts (the n_wf-th); for one that was a liquid row, -1 and
    the unit column inverse_diagonal. Returns (k, n_wf) after them."""
    cdef Py_ssize_t j, i, node, row, next_solution = 0
    cdef const double[:] x
    cdef double value
    for j in range(new.shape[0]):
        node = new[j]
        if base_air[node]:
            row = compact[node]
            s_row[k] = row
            x = solutions[next_solution]
            next_solution += 1
            for i in range(k + 1):
                value = x[s_row[i]] if s_row[i] >= 0 else 0.0
                g[i, k] = value
                if i < k:
                    g[k, i] = value
            for i in range(front_row.shape[0]):
                wf[n_wf, i] = x[front_row[i]]
            s_air[n_wf] = k
            n_wf += 1
        else:
            s_row[k] = -1
            for i in range(k):
                g[i, k] = 0.0
                g[k, i] = 0.0
            g[k, k] = inverse_diagonal
        k += 1
    return k, n_wf


cdef inline double _stored_value(int32_t source, const double[::1] radius,
                                 double prefactor_pi, double length,
                                 const double[::1] bl_values) noexcept:
    """A stored off-diagonal entry: -g of throat ``source`` (g = prefactor_pi r r /
    length), the BL constant it names past the throats, or 0."""
    cdef Py_ssize_t n_throats = radius.shape[0]
    cdef double r
    if source < n_throats:
        r = radius[source]
        return -(prefactor_pi * (r * r) / length)
    if source < n_throats + bl_values.shape[0]:
        return bl_values[source - n_throats]
    return 0.0


cdef inline double _throat_diagonal(const int32_t[:, ::1] diag_throat,
                                    const int32_t[:, ::1] diag_other, Py_ssize_t row,
                                    const double[::1] radius, double prefactor_pi,
                                    double length, const uint8_t[::1] air) noexcept:
    """The throat terms of a diagonal entry, summed slot by slot: g per throat to an air
    neighbour, 2 g per meniscus (row ``row`` of the tables; a slot past the last throat
    adds 0)."""
    cdef Py_ssize_t slot, t
    cdef double r, term, diagonal = 0.0
    for slot in range(4):
        t = diag_throat[row, slot]
        if t >= radius.shape[0]:
            term = 0.0
        else:
            r = radius[t]
            term = (prefactor_pi * (r * r) / length) * (1.0 if air[diag_other[row, slot]]
                                                        else 2.0)
        diagonal = term if slot == 0 else diagonal + term
    return diagonal


def kept_values(const double[::1] radius, double prefactor_pi, double length,
                const double[::1] bl_values, const int32_t[::1] entry_source,
                const int32_t[::1] stored_entries, const int32_t[:, ::1] diag_throat,
                const int32_t[:, ::1] diag_other, const uint8_t[::1] air,
                const double[::1] bl_diagonal, const int32_t[::1] column_first,
                const int64_t[::1] order, double[::1] out):
    """IncrementalVapour._kept_values (the kept factor's stored entries) into ``out``, as
    netmodel.kernels.kept_values computes them: an off-diagonal entry -g of its throat
    (g = prefactor_pi r r / length) or a BL constant, a diagonal g per throat to an air
    neighbour and 2 g per meniscus, summed slot by slot, then its BL diagonal."""
    cdef Py_ssize_t k, u
    for k in range(stored_entries.shape[0]):
        out[k] = _stored_value(entry_source[stored_entries[k]], radius, prefactor_pi, length,
                               bl_values)
    for k in range(order.shape[0]):
        u = order[k]
        out[column_first[k]] = _throat_diagonal(diag_throat, diag_other, u, radius,
                                                prefactor_pi, length, air) + bl_diagonal[u]


def kept_arrays(const double[::1] radius, double prefactor_pi, double length,
                const double[::1] bl_values, const int32_t[::1] sources,
                const int32_t[::1] rows, Py_ssize_t first, Py_ssize_t start,
                const int32_t[::1] column_start, const int32_t[:, ::1] diag_throat,
                const int32_t[:, ::1] diag_other, const uint8_t[::1] air,
                const double[::1] bl_diagonal, const int64_t[::1] order,
                double[::1] data, int32_t[::1] indices, int32_t[::1] indptr):
    """The kept factor's CSC arrays in one pass (IncrementalVapour._kept_matrix): the
    values of kept_values above, from tables already in the kept order (``sources``: the
    entry_source of each stored entry; ``diag_throat``, ``diag_other``: the rows of each
    column's unknown; see _KeptOrder.tables), the row indices ``rows`` - ``first`` and
    the column pointers ``column_start[first:]`` - ``start`` (_KeptOrder.csc's arrays).
    The same operations in the same order as kept_values, so the same numbers."""
    cdef Py_ssize_t k, n_air = order.shape[0]
    for k in range(sources.shape[0]):
        data[k] = _stored_value(sources[k], radius, prefactor_pi, length, bl_values)
        indices[k] = <int32_t>(rows[k] - first)
    for k in range(n_air + 1):
        indptr[k] = <int32_t>(column_start[first + k] - start)
    for k in range(n_air):
        data[indptr[k]] = _throat_diagonal(diag_throat, diag_other, k, radius, prefactor_pi,
                                           length, air) + bl_diagonal[order[k]]


def put_in_front(const int64_t[::1] nodes, const int64_t[::1] lattice_indptr,
                 const int64_t[::1] entry_col, int64_t[::1] rank, int32_t[::1] rows,
                 int32_t[::1] entry, int32_t[::1] column_start, Py_ssize_t first,
                 Py_ssize_t start):
    """_KeptOrder._put_in_front for each of ``nodes`` in turn: the node gets the next
    lower rank, and its column of the lower triangle (its lattice entries to unknowns of
    this rank or later, by rank) is written in front of the stored ones. Returns
    (first, start) after them."""
    cdef Py_ssize_t j, e, i, k, node
    cdef int64_t r
    cdef int64_t col_rank[8]
    cdef int64_t col_entry[8]
    for j in range(nodes.shape[0]):
        node = nodes[j]
        first -= 1
        rank[node] = first
        k = 0
        for e in range(lattice_indptr[node], lattice_indptr[node + 1]):
            r = rank[entry_col[e]]
            if r >= first:
                if k == 8:
                    raise ValueError("put_in_front: more than 8 entries in a column")
                i = k  # insertion by rank (the ranks of one column are distinct)
                while i > 0 and col_rank[i - 1] > r:
                    col_rank[i], col_entry[i] = col_rank[i - 1], col_entry[i - 1]
                    i -= 1
                col_rank[i], col_entry[i] = r, e
                k += 1
        start -= k
        for i in range(k):
            rows[start + i] = col_rank[i]
            entry[start + i] = col_entry[i]
        column_start[first] = start
    return first, start


def tolerance_radii(const double[::1] actual, const double[::1] base,
                    const double[::1] current, double tolerance, double[::1] effective,
                    int64_t[::1] changed):
    """IncrementalVapour.set_radii's radii under a radius tolerance: ``effective`` = the
    ``actual`` radius where it moved from ``base`` by more than ``tolerance`` of it
    (|actual - base| > tolerance base), ``base`` elsewhere; ``changed`` gets the throats
    whose effective radius differs from ``current``, in increasing order. Returns their
    number."""
    cdef Py_ssize_t t, n = 0
    cdef double value, difference
    for t in range(actual.shape[0]):
        difference = actual[t] - base[t]
        if difference < 0.0:
            difference = -difference
        value = actual[t] if difference > tolerance * base[t] else base[t]
        effective[t] = value
        if value != current[t]:
            changed[n] = t
            n += 1
    return n


cdef Py_ssize_t _throat_entries(const int64_t[::1] throats, const int64_t[::1] t_u,
                                const int64_t[::1] t_w, const double[::1] radius,
                                const uint8_t[::1] air, double scale, double two_a,
                                double sign, int64_t[::1] rows, int64_t[::1] cols,
                                double[::1] values, Py_ssize_t n):
    """_contributions(throats, air, radius) times ``sign``, written from place ``n``:
    the air-air links' (u, u, g), then (w, w, g), (u, w, -g), (w, u, -g) blocks, then the
    menisci's (u, u, 2 g) with the air on the u side and (w, w, 2 g) on the w side."""
    cdef Py_ssize_t j, t, u, w, kind
    cdef double g
    for kind in range(6):
        for j in range(throats.shape[0]):
            t = throats[j]
            u, w = t_u[t], t_w[t]
            if kind < 4:
                if not (air[u] and air[w]):
                    continue
            elif kind == 4:
                if not (air[u] and not air[w]):
                    continue
            elif not (air[w] and not air[u]):
                continue
            g = scale * (radius[t] * radius[t]) / two_a
            if kind == 0:
                rows[n], cols[n], values[n] = u, u, sign * g
            elif kind == 1:
                rows[n], cols[n], values[n] = w, w, sign * g
            elif kind == 2:
                rows[n], cols[n], values[n] = u, w, sign * -g
            elif kind == 3:
                rows[n], cols[n], values[n] = w, u, sign * -g
            elif kind == 4:
                rows[n], cols[n], values[n] = u, u, sign * (2 * g)
            else:
                rows[n], cols[n], values[n] = w, w, sign * (2 * g)
            n += 1
    return n


def radius_change(const int64_t[::1] throats, const int64_t[::1] t_u, const int64_t[::1] t_w,
                  const double[::1] radius, const double[::1] radius_before,
                  const uint8_t[::1] air, double scale, double two_a, int64_t[::1] rows,
                  int64_t[::1] cols, double[::1] values):
    """IncrementalVapour._record_change's entries (the change of A on ``throats`` from
    ``radius_before`` to ``radius``, m, with occupancy ``air``): _contributions with the
    new radii, then with the old ones negated, in its order (each conductance g = scale
    r^2 / two_a as _link_conductance computes it), into ``rows``, ``cols``, ``values``
    (room for 8 entries a throat). Returns the number of entries."""
    cdef Py_ssize_t n
    if min(rows.shape[0], cols.shape[0], values.shape[0]) < 8 * throats.shape[0]:
        raise ValueError("radius_change needs room for 8 entries a throat")
    n = _throat_entries(throats, t_u, t_w, radius, air, scale, two_a, 1.0, rows, cols,
                        values, 0)
    return _throat_entries(throats, t_u, t_w, radius_before, air, scale, two_a, -1.0, rows,
                           cols, values, n)


def air_ends(const int64_t[::1] throats, const int64_t[::1] t_u, const int64_t[::1] t_w,
             const uint8_t[::1] air, uint8_t[::1] mark, int64_t[::1] out):
    """The ends of ``throats`` that are air, each once, into ``out`` (room for two a
    throat) in increasing order (np.unique of them); ``mark`` (one per node, all 0) is
    used and left all 0. Returns their number."""
    cdef Py_ssize_t j, i, node, n = 0, end
    cdef int64_t key
    for j in range(throats.shape[0]):
        for end in range(2):
            node = t_u[throats[j]] if end == 0 else t_w[throats[j]]
            if air[node] and not mark[node]:
                mark[node] = 1
                out[n] = node
                n += 1
    for j in range(n):
        mark[out[j]] = 0
    for j in range(1, n):  # insertion sort: a few to a few hundred ends
        key = out[j]
        i = j - 1
        while i >= 0 and out[i] > key:
            out[i + 1] = out[i]
            i -= 1
        out[i + 1] = key
    return n


def front_nodes(const int64_t[::1] t_u, const int64_t[::1] t_w, const uint8_t[::1] air,
                uint8_t[::1] mark, int64_t[::1] out):
    """IncrementalVapour._front_rows' fronts: the air end of every throat whose other end
    is liquid, each once, in increasing order (np.unique of them), into ``out`` (room for
    one a node); ``mark`` (one per node, all 0) is used and left all 0. Returns their
    number."""
    cdef Py_ssize_t j, node, n = 0
    for j in range(t_u.shape[0]):
        if air[t_u[j]] and not air[t_w[j]]:
            mark[t_u[j]] = 1
        elif air[t_w[j]] and not air[t_u[j]]:
            mark[t_w[j]] = 1
    for node in range(mark.shape[0]):
        if mark[node]:
            mark[node] = 0
            out[n] = node
            n += 1
    return n


def join_update(const int64_t[::1] nodes, int64_t[::1] position, Py_ssize_t k,
                const uint8_t[::1] base_air, const int64_t[::1] compact, int64_t[::1] new,
                int64_t[::1] rows):
    """IncrementalVapour._touch's selection: each of ``nodes`` not in S (position < 0; a
    node named twice joins once) joins it at position k, k + 1, ..., in order, into
    ``new``; of those, the ones air in the kept factor give their row of it (``compact``)
    into ``rows``. Returns (the number joining, the number of rows)."""
    cdef Py_ssize_t j, node, n_new = 0, n_rows = 0
    for j in range(nodes.shape[0]):
        node = nodes[j]
        if position[node] < 0:
            position[node] = k + n_new
            new[n_new] = node
            n_new += 1
            if base_air[node]:
                rows[n_rows] = compact[node]
                n_rows += 1
    return n_new, n_rows
