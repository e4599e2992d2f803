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

The kernels take their arrays as NumPy arrays by their data pointers (_arrays.pxi: the
checks a typed memoryview makes, without its buffer request at every call); an array of
uint8 may be a boolean one.
"""

import numpy as np

from libc.math cimport fabs, isfinite, sqrt
from libc.stdint cimport int32_t, int64_t, uint8_t

include "_arrays.pxi"

cdef double INF = float("inf")
cdef double PI = np.pi
cdef double PI_6 = np.pi / 6.0  #: as NumPy's np.pi / 6.0


cdef inline double _cap_volume(double curvature, double r, double r4,
                               double pi_6) noexcept:
    """meniscus_volume(curvature, r) (m^3) as :mod:`netmodel.meniscus` evaluates it, with
    r4 = r**4 (m^4) and pi_6 = np.pi / 6: C r / 2 clipped to [0, 1] (np.maximum, then
    np.minimum, which keep a nan), then its product in order."""
    cdef double x = curvature * r / 2.0
    if x < 0.0:
        x = 0.0
    if x > 1.0:
        x = 1.0
    cdef double cap = 2.0 * x / r
    cdef double s = sqrt((1.0 - x) * (1.0 + x))
    cdef double one_s = 1.0 + s
    return pi_6 * cap * r4 * (2.0 + s) / (one_s * one_s)


def critical_deficits(owner_a, radius_a, throat_a, throat_radius4_a, n_pores_a, alive_a,
                      double pore_volume, double pi_6, out_a):
    """:func:`netmodel.clusters.critical_deficits` of menisci with owners ``owner``, radii
    ``radius`` (m) in throats ``throat`` whose r^4 is ``throat_radius4`` (m^4, per
    throat; ``throat`` None: one r^4 per meniscus): V*_c (m^3) per cluster id into
    ``out``; ``pi_6`` = np.pi / 6. Per meniscus
    meniscus_volume(2 / rmax, r) as :mod:`netmodel.meniscus` evaluates it, summed per
    cluster in meniscus order (as np.bincount does)."""
    cdef const int64_t *owner = _i64(owner_a, "owner")
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const int64_t *throat = NULL if throat_a is None else _i64(throat_a, "throat")
    cdef const double *throat_radius4 = _f64(throat_radius4_a, "throat_radius4")
    cdef const int64_t *n_pores = _i64(n_pores_a, "n_pores")
    cdef const uint8_t *alive = _u8(alive_a, "alive")
    cdef double *out = _f64_out(out_a, "out")
    cdef Py_ssize_t k, c, n = _n(owner_a), n_ids = _n(n_pores_a)
    rmax_a = np.zeros(n_ids)
    cdef double *rmax = _f64_out(rmax_a, "rmax")  # the largest meniscus radius per id
    for k in range(n):
        if radius[k] > rmax[owner[k]]:
            rmax[owner[k]] = radius[k]
    for c in range(n_ids):
        out[c] = 0.0
    for k in range(n):
        out[owner[k]] += _cap_volume(2.0 / rmax[owner[k]], radius[k],
                                     throat_radius4[k if throat == NULL else throat[k]], pi_6)
    for c in range(n_ids):
        if not alive[c]:
            out[c] = INF
        elif n_pores[c] == 1:
            out[c] = pore_volume
        elif n_pores[c] * pore_volume < out[c]:
            out[c] = n_pores[c] * pore_volume


def next_event(alive_a, deficit_a, threshold_a, q_a, double critical_factor):
    """(burst, c_next, dt): whether any live cluster is at its threshold (deficit >=
    threshold * critical_factor, :func:`netmodel.drying.critical_clusters`), else the
    cluster that reaches its threshold first at rates ``q`` (m^3/s) and the time (s) until
    then (:func:`netmodel.drying.time_to_thresholds` and its first minimum; inf when no
    cluster evaporates)."""
    cdef const uint8_t *alive = _u8(alive_a, "alive")
    cdef const double *deficit = _f64(deficit_a, "deficit")
    cdef const double *threshold = _f64(threshold_a, "threshold")
    cdef const double *q = _f64(q_a, "q")
    cdef Py_ssize_t c, n = _n(alive_a), best = 0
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


def invasion_pore(alive_a, deficit_a, threshold_a, double critical_factor, Py_ssize_t forced,
                  owner_a, radius_a, key_a, liquid_pore_a):
    """(c, pore) when exactly one cluster is critical (``forced``, if >= 0, counts as
    critical): that cluster and the liquid pore behind its largest meniscus (tie: the
    smallest key), as :meth:`netmodel.drying.DryingModel.advance` picks it; (-1, -1)
    when several are (or none has a meniscus), for the general rule."""
    cdef const uint8_t *alive = _u8(alive_a, "alive")
    cdef const double *deficit = _f64(deficit_a, "deficit")
    cdef const double *threshold = _f64(threshold_a, "threshold")
    cdef const int64_t *owner = _i64(owner_a, "owner")
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const int64_t *key = _i64(key_a, "key")
    cdef const int64_t *liquid_pore = _i64(liquid_pore_a, "liquid_pore")
    cdef Py_ssize_t c, k, n = _n(alive_a), found = -1, best = -1
    cdef double r_best = -INF
    for c in range(n):
        if c == forced or (alive[c] and deficit[c] >= threshold[c] * critical_factor):
            if found >= 0:
                return -1, -1
            found = c
    if found < 0:
        return -1, -1
    for k in range(_n(owner_a)):
        if owner[k] == found and (radius[k] > r_best or (
                best >= 0 and radius[k] == r_best and key[k] < key[best])):
            r_best, best = radius[k], k
    if best < 0:
        return -1, -1
    return found, liquid_pore[best]


def interface_empty(Py_ssize_t pore, liquid_a, pore_throat_a, pore_other_a, slot_a, throat_a,
                    liquid_pore_a, air_pore_a, bl_column_a, Py_ssize_t count,
                    int64_t bl_code, int64_t wall_code):
    """:meth:`netmodel.interface.Interface.empty` on its arrays: pore ``pore`` just emptied
    (``liquid`` says so already); its menisci to air and the BL go (swapped with the
    last), its throats to liquid neighbours become menisci, throat by throat in the
    pore's order. The arrays must have room for 4 more; returns the new count."""
    cdef Py_ssize_t n_pores = 0, n_slots = 0, j, t, o, k, last
    cdef const uint8_t *liquid = _u8(liquid_a, "liquid")
    cdef const int64_t *pore_throat = <const int64_t *>_matrix(
        pore_throat_a, cnp.NPY_INT64, False, "pore_throat", &n_pores, &n_slots)
    cdef const int64_t *pore_other = <const int64_t *>_matrix(
        pore_other_a, cnp.NPY_INT64, False, "pore_other", &n_pores, &n_slots)
    cdef int64_t *slot = _i64_out(slot_a, "slot")
    cdef int64_t *throat = _i64_out(throat_a, "throat")
    cdef int64_t *liquid_pore = _i64_out(liquid_pore_a, "liquid_pore")
    cdef int64_t *air_pore = _i64_out(air_pore_a, "air_pore")
    cdef int64_t *bl_column = _i64_out(bl_column_a, "bl_column")
    if n_slots != 4 or not 0 <= pore < n_pores:
        raise ValueError("interface_empty: (n, 4) tables and a pore in them are needed")
    if min(_n(throat_a), _n(liquid_pore_a), _n(air_pore_a), _n(bl_column_a)) < count + 4:
        raise ValueError("the interface arrays need room for 4 more menisci")
    for j in range(4):
        t = pore_throat[4 * pore + j]
        o = pore_other[4 * pore + j]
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


def air_neighbours(Py_ssize_t pore, throats_a, t_u_a, t_w_a, air_a, others_a):
    """The other ends of ``throats`` (a pore's, in its order) that are air, into
    ``others`` (room for each throat); returns how many."""
    cdef const int64_t *throats = _i64(throats_a, "throats")
    cdef const int64_t *t_u = _i64(t_u_a, "t_u")
    cdef const int64_t *t_w = _i64(t_w_a, "t_w")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef int64_t *others = _i64_out(others_a, "others")
    cdef Py_ssize_t j, o, n = 0
    if _n(others_a) < _n(throats_a):
        raise ValueError("air_neighbours needs room for every throat")
    for j in range(_n(throats_a)):
        o = t_w[throats[j]] if t_u[throats[j]] == pore else t_u[throats[j]]
        if air[o]:
            others[n] = o
            n += 1
    return n


cdef Py_ssize_t _diagonal(int64_t *rows, int64_t *cols, double *values,
                          Py_ssize_t n, int64_t* nodes, double* terms, Py_ssize_t count) noexcept:
    """Write ``count`` diagonal entries (nodes[j], nodes[j], terms[j]) from place ``n``."""
    cdef Py_ssize_t j
    for j in range(count):
        rows[n], cols[n], values[n] = nodes[j], nodes[j], terms[j]
        n += 1
    return n


def emptied_change(Py_ssize_t pore, throats_a, t_u_a, t_w_a, radius_a, air_a,
                   double scale, double two_a, double liquid_diagonal, rows_a, cols_a,
                   values_a):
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
    cdef const int64_t *throats = _i64(throats_a, "throats")
    cdef const int64_t *t_u = _i64(t_u_a, "t_u")
    cdef const int64_t *t_w = _i64(t_w_a, "t_w")
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef int64_t *rows = _i64_out(rows_a, "rows")
    cdef int64_t *cols = _i64_out(cols_a, "cols")
    cdef double *values = _f64_out(values_a, "values")
    cdef Py_ssize_t n_throats = _n(throats_a)
    if n_throats > 4 or min(_n(rows_a), _n(cols_a), _n(values_a)) < 5 * n_throats + 1:
        raise ValueError("emptied_change takes <= 4 throats and room for 5 entries each + 1")
    for j in range(n_throats):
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


def add_changes(d_a, position_a, rows_a, cols_a, values_a):
    """D[position[row], position[col]] += value, entry by entry in order (np.add.at)."""
    cdef Py_ssize_t k, n_d = 0, ld = 0
    cdef double *d = <double *>_matrix(d_a, cnp.NPY_FLOAT64, True, "d", &n_d, &ld)
    cdef const int64_t *position = _i64(position_a, "position")
    cdef const int64_t *rows = _i64(rows_a, "rows")
    cdef const int64_t *cols = _i64(cols_a, "cols")
    cdef const double *values = _f64(values_a, "values")
    if _n(cols_a) < _n(rows_a) or _n(values_a) < _n(rows_a):
        raise ValueError("add_changes: rows, cols and values of one length are needed")
    for k in range(_n(rows_a)):
        d[position[rows[k]] * ld + position[cols[k]]] += values[k]


def psi_at(nodes_a, psi0_a, front_pos_a, front_correction_a, position_a, s_row_a, z_a,
           double liquid_diagonal, out_a):
    """psi at ``nodes`` from the low-rank update, as IncrementalVapour.psi assembles it:
    psi0 minus the correction, which is ``front_correction`` at A0's fronts (``front_pos``:
    their place, -1 elsewhere; empty when no unknown of S was air in A0), z_j /
    liquid_diagonal at the unknowns of S that were liquid rows (``s_row`` -1), 0
    elsewhere."""
    cdef const int64_t *nodes = _i64(nodes_a, "nodes")
    cdef const double *psi0 = _f64(psi0_a, "psi0")
    cdef const int64_t *front_pos = _i64(front_pos_a, "front_pos")
    cdef const double *front_correction = _f64(front_correction_a, "front_correction")
    cdef const int64_t *position = _i64(position_a, "position")
    cdef const int64_t *s_row = _i64(s_row_a, "s_row")
    cdef const double *z = _f64(z_a, "z")
    cdef double *out = _f64_out(out_a, "out")
    cdef Py_ssize_t k, node, p, n_front = _n(front_correction_a)
    cdef double correction
    if _n(out_a) < _n(nodes_a):
        raise ValueError("psi_at: room for every node is needed")
    for k in range(_n(nodes_a)):
        node = nodes[k]
        correction = 0.0
        if front_pos[node] >= 0 and n_front > 0:
            correction = front_correction[front_pos[node]]
        else:
            p = position[node]
            if p >= 0 and s_row[p] < 0:
                correction = z[p] / liquid_diagonal
        out[k] = psi0[node] - correction


def cluster_rates(radius_a, psi_a, owner_a, double scale, double a, double liquid_density,
                  out_a):
    """Q_c (m^3/s) per cluster id into ``out`` (zeros on entry): each meniscus's rate
    max(g_m psi, 0) / rho_l with g_m = scale r r / a (:func:`netmodel.vapour.meniscus_rates`,
    ``scale`` = rho_v_sat D pi), summed per cluster in meniscus order (np.bincount)."""
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const double *psi = _f64(psi_a, "psi")
    cdef const int64_t *owner = _i64(owner_a, "owner")
    cdef double *out = _f64_out(out_a, "out")
    cdef Py_ssize_t k
    cdef double rate
    if _n(psi_a) < _n(radius_a) or _n(owner_a) < _n(radius_a):
        raise ValueError("cluster_rates: radius, psi and owner of one length are needed")
    for k in range(_n(radius_a)):
        rate = scale * radius[k] * radius[k] / a * psi[k]
        if rate < 0.0:  # np.maximum(rate, 0.0), which keeps a nan
            rate = 0.0
        out[owner[k]] += rate / liquid_density


def fill_update(new_a, base_air_a, compact_a, list solutions, Py_ssize_t k, s_row_a, g_a,
                wf_a, front_row_a, Py_ssize_t n_wf, double inverse_diagonal, s_air_a):
    """IncrementalVapour._touch's bookkeeping after its solves: unknowns ``new`` join S
    at positions k, k + 1, ...; for one that was air in A0 (the next of ``solutions``, its
    A0^-1 e_row over the factor's rows) its row in the factor, its column and row of G
    and its row of W at A0's fronts (the n_wf-th); for one that was a liquid row, -1 and
    the unit column inverse_diagonal. Returns (k, n_wf) after them."""
    cdef Py_ssize_t j, i, node, row, next_solution = 0, n_g = 0, ld_g = 0
    cdef Py_ssize_t n_rows_wf = 0, ld_wf = 0
    cdef const double[:] x
    cdef double value
    cdef const int64_t *new = _i64(new_a, "new")
    cdef const uint8_t *base_air = _u8(base_air_a, "base_air")
    cdef const int64_t *compact = _i64(compact_a, "compact")
    cdef int64_t *s_row = _i64_out(s_row_a, "s_row")
    cdef double *g = <double *>_matrix(g_a, cnp.NPY_FLOAT64, True, "g", &n_g, &ld_g)
    cdef double *wf = <double *>_matrix(wf_a, cnp.NPY_FLOAT64, True, "wf", &n_rows_wf, &ld_wf)
    cdef const int64_t *front_row = _i64(front_row_a, "front_row")
    cdef int64_t *s_air = _i64_out(s_air_a, "s_air")
    cdef Py_ssize_t n_new = _n(new_a), n_front = _n(front_row_a)
    if (k + n_new > min(n_g, ld_g, _n(s_row_a)) or n_wf + n_new > min(n_rows_wf, _n(s_air_a))
            or n_front > ld_wf):
        raise ValueError("fill_update: G, W, s_row and s_air need room for the new unknowns")
    for j in range(n_new):
        node = new[j]
        if base_air[node]:
            row = compact[node]
            s_row[k] = row
            x = solutions[next_solution]  # a memoryview: one to three an event
            next_solution += 1
            for i in range(k + 1):
                value = x[s_row[i]] if s_row[i] >= 0 else 0.0
                g[i * ld_g + k] = value
                if i < k:
                    g[k * ld_g + i] = value
            for i in range(n_front):
                wf[n_wf * ld_wf + i] = x[front_row[i]]
            s_air[n_wf] = k
            n_wf += 1
        else:
            s_row[k] = -1
            for i in range(k):
                g[i * ld_g + k] = 0.0
                g[k * ld_g + i] = 0.0
            g[k * ld_g + k] = inverse_diagonal
        k += 1
    return k, n_wf


cdef inline double _stored_value(int32_t source, const double *radius, Py_ssize_t n_throats,
                                 double prefactor_pi, double length,
                                 const double *bl_values, Py_ssize_t n_bl) noexcept:
    """A stored off-diagonal entry: -g of throat ``source`` (g = prefactor_pi r r /
    length), the BL constant it names past the throats, or 0."""
    cdef double r
    if source < n_throats:
        r = radius[source]
        return -(prefactor_pi * (r * r) / length)
    if source < n_throats + n_bl:
        return bl_values[source - n_throats]
    return 0.0


cdef inline double _throat_diagonal(const int32_t *diag_throat, const int32_t *diag_other,
                                    Py_ssize_t row, const double *radius,
                                    Py_ssize_t n_throats, double prefactor_pi, double length,
                                    const uint8_t *air) noexcept:
    """The throat terms of a diagonal entry, summed slot by slot: g per throat to an air
    neighbour, 2 g per meniscus (row ``row`` of the tables; a slot past the last throat
    adds 0)."""
    cdef Py_ssize_t slot, t
    cdef double r, term, diagonal = 0.0
    for slot in range(4):
        t = diag_throat[4 * row + slot]
        if t >= n_throats:
            term = 0.0
        else:
            r = radius[t]
            term = (prefactor_pi * (r * r) / length) * (1.0 if air[diag_other[4 * row + slot]]
                                                        else 2.0)
        diagonal = term if slot == 0 else diagonal + term
    return diagonal


cdef inline const int32_t *_table(object table, Py_ssize_t rows, const char *name) except? NULL:
    """The data of a diagonal table (``rows`` x 4 int32: a throat or a node per slot)."""
    cdef Py_ssize_t n = 0, slots = 0
    cdef const int32_t *data = <const int32_t *>_matrix(table, cnp.NPY_INT32, False, name,
                                                          &n, &slots)
    if slots != 4 or n < rows:
        raise ValueError(f"{name.decode()}: a table of 4 slots a row for every node is needed")
    return data


def kept_values(radius_a, double prefactor_pi, double length, bl_values_a, entry_source_a,
                stored_entries_a, diag_throat_a, diag_other_a, air_a, bl_diagonal_a,
                column_first_a, order_a, out_a):
    """IncrementalVapour._kept_values (the kept factor's stored entries) into ``out``, as
    netmodel.kernels.kept_values computes them: an off-diagonal entry -g of its throat
    (g = prefactor_pi r r / length) or a BL constant, a diagonal g per throat to an air
    neighbour and 2 g per meniscus, summed slot by slot, then its BL diagonal."""
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const double *bl_values = _f64(bl_values_a, "bl_values")
    cdef const int32_t *entry_source = _i32(entry_source_a, "entry_source")
    cdef const int32_t *stored_entries = _i32(stored_entries_a, "stored_entries")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef const int32_t *diag_throat = _table(diag_throat_a, _n(air_a), "diag_throat")
    cdef const int32_t *diag_other = _table(diag_other_a, _n(air_a), "diag_other")
    cdef const double *bl_diagonal = _f64(bl_diagonal_a, "bl_diagonal")
    cdef const int32_t *column_first = _i32(column_first_a, "column_first")
    cdef const int64_t *order = _i64(order_a, "order")
    cdef double *out = _f64_out(out_a, "out")
    cdef Py_ssize_t k, u, n_throats = _n(radius_a), n_bl = _n(bl_values_a)
    for k in range(_n(stored_entries_a)):
        out[k] = _stored_value(entry_source[stored_entries[k]], radius, n_throats,
                               prefactor_pi, length, bl_values, n_bl)
    for k in range(_n(order_a)):
        u = order[k]
        out[column_first[k]] = _throat_diagonal(diag_throat, diag_other, u, radius, n_throats,
                                                prefactor_pi, length, air) + bl_diagonal[u]


def kept_arrays(radius_a, double prefactor_pi, double length, bl_values_a, sources_a, rows_a,
                Py_ssize_t first, Py_ssize_t start, column_start_a, diag_throat_a,
                diag_other_a, air_a, bl_diagonal_a, order_a, data_a, indices_a, indptr_a):
    """The kept factor's CSC arrays in one pass (IncrementalVapour._kept_matrix): the
    values of kept_values above, from tables already in the kept order (``sources``: the
    entry_source of each stored entry; ``diag_throat``, ``diag_other``: the rows of each
    column's unknown; see _KeptOrder.tables), the row indices ``rows`` - ``first`` and
    the column pointers ``column_start[first:]`` - ``start`` (_KeptOrder.csc's arrays).
    The same operations in the same order as kept_values, so the same numbers."""
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const double *bl_values = _f64(bl_values_a, "bl_values")
    cdef const int32_t *sources = _i32(sources_a, "sources")
    cdef const int32_t *rows = _i32(rows_a, "rows")
    cdef const int32_t *column_start = _i32(column_start_a, "column_start")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef const double *bl_diagonal = _f64(bl_diagonal_a, "bl_diagonal")
    cdef const int64_t *order = _i64(order_a, "order")
    cdef double *data = _f64_out(data_a, "data")
    cdef int32_t *indices = _i32_out(indices_a, "indices")
    cdef int32_t *indptr = _i32_out(indptr_a, "indptr")
    cdef Py_ssize_t k, n_air = _n(order_a), n_throats = _n(radius_a), n_bl = _n(bl_values_a)
    cdef const int32_t *diag_throat = _table(diag_throat_a, n_air, "diag_throat")
    cdef const int32_t *diag_other = _table(diag_other_a, n_air, "diag_other")
    if (_n(data_a) < _n(sources_a) or _n(indices_a) < _n(sources_a) or _n(indptr_a) < n_air + 1
            or _n(rows_a) < _n(sources_a)):
        raise ValueError("kept_arrays: room for every stored entry and column is needed")
    for k in range(_n(sources_a)):
        data[k] = _stored_value(sources[k], radius, n_throats, prefactor_pi, length, bl_values,
                                n_bl)
        indices[k] = <int32_t>(rows[k] - first)
    for k in range(n_air + 1):
        indptr[k] = <int32_t>(column_start[first + k] - start)
    for k in range(n_air):
        data[indptr[k]] = _throat_diagonal(diag_throat, diag_other, k, radius, n_throats,
                                           prefactor_pi, length, air) + bl_diagonal[order[k]]


def put_in_front(nodes_a, lattice_indptr_a, entry_col_a, rank_a, rows_a, entry_a,
                 column_start_a, Py_ssize_t first, Py_ssize_t start):
    """_KeptOrder._put_in_front for each of ``nodes`` in turn: the node gets the next
    lower rank, and its column of the lower triangle (its lattice entries to unknowns of
    this rank or later, by rank) is written in front of the stored ones. Returns
    (first, start) after them."""
    cdef Py_ssize_t j, e, i, k, node
    cdef int64_t r
    cdef int64_t col_rank[8]
    cdef int64_t col_entry[8]
    cdef const int64_t *nodes = _i64(nodes_a, "nodes")
    cdef const int64_t *lattice_indptr = _i64(lattice_indptr_a, "lattice_indptr")
    cdef const int64_t *entry_col = _i64(entry_col_a, "entry_col")
    cdef int64_t *rank = _i64_out(rank_a, "rank")
    cdef int32_t *rows = _i32_out(rows_a, "rows")
    cdef int32_t *entry = _i32_out(entry_a, "entry")
    cdef int32_t *column_start = _i32_out(column_start_a, "column_start")
    for j in range(_n(nodes_a)):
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


def tolerance_radii(actual_a, base_a, current_a, double tolerance, effective_a, changed_a):
    """IncrementalVapour.set_radii's radii under a radius tolerance: ``effective`` = the
    ``actual`` radius where it moved from ``base`` by more than ``tolerance`` of it
    (|actual - base| > tolerance base), ``base`` elsewhere; ``changed`` gets the throats
    whose effective radius differs from ``current``, in increasing order. Returns their
    number."""
    cdef const double *actual = _f64(actual_a, "actual")
    cdef const double *base = _f64(base_a, "base")
    cdef const double *current = _f64(current_a, "current")
    cdef double *effective = _f64_out(effective_a, "effective")
    cdef int64_t *changed = _i64_out(changed_a, "changed")
    cdef Py_ssize_t t, n = 0, n_throats = _n(actual_a)
    cdef double value, a, b
    if min(_n(base_a), _n(current_a), _n(effective_a), _n(changed_a)) < n_throats:
        raise ValueError("tolerance_radii: arrays of one length are needed")
    # without branches (a select, and the throat written at the next place whether or not
    # the count moves on: changed has a place per throat): a run's arrays are cold in the
    # caches here, and a branch on each throat's values held back the loads behind it
    # (the same results; benchmarks/trees.py measures the change)
    for t in range(n_throats):
        a, b = actual[t], base[t]
        value = a if fabs(a - b) > tolerance * b else b
        effective[t] = value
        changed[n] = t
        n += value != current[t]
    return n


cdef Py_ssize_t _throat_entries(const int64_t *throats, Py_ssize_t n_throats,
                                const int64_t *t_u, const int64_t *t_w, const double *radius,
                                const uint8_t *air, double scale, double two_a,
                                double sign, int64_t *rows, int64_t *cols,
                                double *values, Py_ssize_t n) noexcept:
    """_contributions(throats, air, radius) times ``sign``, written from place ``n``:
    the air-air links' (u, u, g), then (w, w, g), (u, w, -g), (w, u, -g) blocks, then the
    menisci's (u, u, 2 g) with the air on the u side and (w, w, 2 g) on the w side."""
    cdef Py_ssize_t j, t, u, w, kind
    cdef double g
    for kind in range(6):
        for j in range(n_throats):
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


def radius_change(throats_a, t_u_a, t_w_a, radius_a, radius_before_a, air_a, double scale,
                  double two_a, rows_a, cols_a, values_a):
    """IncrementalVapour._record_change's entries (the change of A on ``throats`` from
    ``radius_before`` to ``radius``, m, with occupancy ``air``): _contributions with the
    new radii, then with the old ones negated, in its order (each conductance g = scale
    r^2 / two_a as _link_conductance computes it), into ``rows``, ``cols``, ``values``
    (room for 8 entries a throat). Returns the number of entries."""
    cdef const int64_t *throats = _i64(throats_a, "throats")
    cdef const int64_t *t_u = _i64(t_u_a, "t_u")
    cdef const int64_t *t_w = _i64(t_w_a, "t_w")
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const double *radius_before = _f64(radius_before_a, "radius_before")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef int64_t *rows = _i64_out(rows_a, "rows")
    cdef int64_t *cols = _i64_out(cols_a, "cols")
    cdef double *values = _f64_out(values_a, "values")
    cdef Py_ssize_t n, n_throats = _n(throats_a)
    if min(_n(rows_a), _n(cols_a), _n(values_a)) < 8 * n_throats:
        raise ValueError("radius_change needs room for 8 entries a throat")
    n = _throat_entries(throats, n_throats, t_u, t_w, radius, air, scale, two_a, 1.0, rows,
                        cols, values, 0)
    return _throat_entries(throats, n_throats, t_u, t_w, radius_before, air, scale, two_a,
                           -1.0, rows, cols, values, n)


def air_ends(throats_a, t_u_a, t_w_a, air_a, mark_a, out_a):
    """The ends of ``throats`` that are air, each once, into ``out`` (room for two a
    throat) in increasing order (np.unique of them); ``mark`` (one per node, all 0) is
    used and left all 0. Returns their number."""
    cdef const int64_t *throats = _i64(throats_a, "throats")
    cdef const int64_t *t_u = _i64(t_u_a, "t_u")
    cdef const int64_t *t_w = _i64(t_w_a, "t_w")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef uint8_t *mark = _u8_out(mark_a, "mark")
    cdef int64_t *out = _i64_out(out_a, "out")
    cdef Py_ssize_t j, i, node, n = 0, end
    cdef int64_t key
    if _n(out_a) < 2 * _n(throats_a):
        raise ValueError("air_ends needs room for two ends a throat")
    for j in range(_n(throats_a)):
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


def front_nodes(t_u_a, t_w_a, air_a, mark_a, out_a):
    """IncrementalVapour._front_rows' fronts: the air end of every throat whose other end
    is liquid, each once, in increasing order (np.unique of them), into ``out`` (room for
    one a node); ``mark`` (one per node, all 0) is used and left all 0. Returns their
    number."""
    cdef const int64_t *t_u = _i64(t_u_a, "t_u")
    cdef const int64_t *t_w = _i64(t_w_a, "t_w")
    cdef const uint8_t *air = _u8(air_a, "air")
    cdef uint8_t *mark = _u8_out(mark_a, "mark")
    cdef int64_t *out = _i64_out(out_a, "out")
    cdef Py_ssize_t j, node, n = 0
    if _n(t_w_a) < _n(t_u_a) or _n(out_a) < _n(mark_a):
        raise ValueError("front_nodes: both ends of every throat and room for every node")
    for j in range(_n(t_u_a)):
        if air[t_u[j]] and not air[t_w[j]]:
            mark[t_u[j]] = 1
        elif air[t_w[j]] and not air[t_u[j]]:
            mark[t_w[j]] = 1
    for node in range(_n(mark_a)):
        if mark[node]:
            mark[node] = 0
            out[n] = node
            n += 1
    return n


def join_update(nodes_a, position_a, Py_ssize_t k, base_air_a, compact_a, new_a, rows_a):
    """IncrementalVapour._touch's selection: each of ``nodes`` not in S (position < 0; a
    node named twice joins once) joins it at position k, k + 1, ..., in order, into
    ``new``; of those, the ones air in the kept factor give their row of it (``compact``)
    into ``rows``. Returns (the number joining, the number of rows)."""
    cdef const int64_t *nodes = _i64(nodes_a, "nodes")
    cdef int64_t *position = _i64_out(position_a, "position")
    cdef const uint8_t *base_air = _u8(base_air_a, "base_air")
    cdef const int64_t *compact = _i64(compact_a, "compact")
    cdef int64_t *new = _i64_out(new_a, "new")
    cdef int64_t *rows = _i64_out(rows_a, "rows")
    cdef Py_ssize_t j, node, n_new = 0, n_rows = 0
    if _n(new_a) < _n(nodes_a) or _n(rows_a) < _n(nodes_a):
        raise ValueError("join_update needs room for every node")
    for j in range(_n(nodes_a)):
        node = nodes[j]
        if position[node] < 0:
            position[node] = k + n_new
            new[n_new] = node
            n_new += 1
            if base_air[node]:
                rows[n_rows] = compact[node]
                n_rows += 1
    return n_new, n_rows


def menisci_arrays(Py_ssize_t count, throat_a, liquid_pore_a, air_pore_a, bl_column_a,
                   radius_a, key_a, cluster_a):
    """Interface.menisci and DryingModel.pattern's arrays in one pass: new arrays of the
    first ``count`` entries of the interface's ``liquid_pore``, ``air_pore``,
    ``bl_column`` and ``throat``, the radii ``radius[throat]`` (m) and tie-break keys
    ``key[throat]`` of those throats, each meniscus's owner ``cluster[liquid_pore]``
    (``cluster``: the cluster id per pore, flat), and the vapour unknown in front of it
    (its air pore, or n_pores + its BL column, n_pores = len(cluster)); returns the
    eight, in that order. An index out of its array raises IndexError, as NumPy's
    indexing does."""
    cdef const int64_t *throat = _i64(throat_a, "throat")
    cdef const int64_t *liquid_pore = _i64(liquid_pore_a, "liquid_pore")
    cdef const int64_t *air_pore = _i64(air_pore_a, "air_pore")
    cdef const int64_t *bl_column = _i64(bl_column_a, "bl_column")
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const int64_t *key = _i64(key_a, "key")
    cdef const int64_t *cluster = _i64(cluster_a, "cluster")
    cdef Py_ssize_t k, t, p, n_throats = min(_n(radius_a), _n(key_a)), n_pores = _n(cluster_a)
    if count < 0 or count > min(_n(throat_a), _n(liquid_pore_a), _n(air_pore_a),
                                _n(bl_column_a)):
        raise ValueError("menisci_arrays: count past the interface arrays")
    cdef cnp.npy_intp size = count
    lp_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    ap_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    bl_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    r_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_FLOAT64, 0)
    key_out_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    t_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    owner_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    front_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_INT64, 0)
    cdef int64_t *front = <int64_t *>cnp.PyArray_DATA(front_a)
    cdef int64_t *lp = <int64_t *>cnp.PyArray_DATA(lp_a)
    cdef int64_t *ap = <int64_t *>cnp.PyArray_DATA(ap_a)
    cdef int64_t *bl = <int64_t *>cnp.PyArray_DATA(bl_a)
    cdef double *r = <double *>cnp.PyArray_DATA(r_a)
    cdef int64_t *key_out = <int64_t *>cnp.PyArray_DATA(key_out_a)
    cdef int64_t *t_out = <int64_t *>cnp.PyArray_DATA(t_a)
    cdef int64_t *owner = <int64_t *>cnp.PyArray_DATA(owner_a)
    for k in range(count):
        t = throat[k]
        p = liquid_pore[k]
        if not (0 <= t < n_throats and 0 <= p < n_pores):
            raise IndexError(f"menisci_arrays: meniscus {k} names throat {t}, pore {p}")
        lp[k], ap[k], bl[k], t_out[k] = p, air_pore[k], bl_column[k], t
        r[k] = radius[t]
        key_out[k] = key[t]
        owner[k] = cluster[p]
        front[k] = n_pores + bl_column[k] if bl_column[k] >= 0 else air_pore[k]
    return lp_a, ap_a, bl_a, r_a, key_out_a, t_a, owner_a, front_a


def count_joins(nodes_a, position_a, base_air_a):
    """IncrementalVapour._joins: how many of ``nodes`` are not in S (position < 0) and
    were air in the kept factor."""
    cdef const int64_t *nodes = _i64(nodes_a, "nodes")
    cdef const int64_t *position = _i64(position_a, "position")
    cdef const uint8_t *base_air = _u8(base_air_a, "base_air")
    cdef Py_ssize_t j, n = 0, n_nodes = min(_n(position_a), _n(base_air_a))
    for j in range(_n(nodes_a)):
        if not 0 <= nodes[j] < n_nodes:
            raise IndexError(f"count_joins: node {nodes[j]} out of range")
        n += position[nodes[j]] < 0 and base_air[nodes[j]]
    return n


def common_curvature(double deficit, radius_a, radius4_a, double rtol, long max_iter,
                     sin, cos, arcsin):
    """:func:`netmodel.meniscus.cluster_curvature` of one cluster (the split rule's union
    of menisci, :func:`netmodel.clusters.split_deficit`): its curvature C (1/m) at
    ``deficit`` (m^3) over the menisci of radii ``radius`` (m; ``radius4`` = radius**4 as
    NumPy computes it, m^4). The same operations in the same order as the NumPy rule on
    one cluster (its bincounts are sums in meniscus order), so the same number bit for
    bit; the angle's sin, cos and arcsin are NumPy's own (``sin``, ``cos``, ``arcsin``:
    np.sin, np.cos, np.arcsin, a call each per Newton step), as they need not be the C
    library's."""
    cdef const double *radius = _f64(radius_a, "radius")
    cdef const double *radius4 = _f64(radius4_a, "radius4")
    cdef Py_ssize_t k, it, m = _n(radius_a)
    cdef double rmax = 0.0, c_hi, v_star = 0.0, r4_sum = 0.0, r, x, c, s, one_s, shape
    cdef double ci, th, lo, hi, v, dv, f, df, step, th_new, tol
    cdef double pi_6 = PI_6, half_pi = 0.5 * PI
    cdef bint going, narrow
    if _n(radius4_a) != m:
        raise ValueError("common_curvature: radius and radius4 of one length are needed")
    for k in range(m):  # np.maximum.at: a nan stays
        r = radius[k]
        if r > rmax or r != r:
            rmax = r
    if not rmax > 0.0:  # no meniscus: C = 0
        return 0.0
    c_hi = 2.0 / rmax
    for k in range(m):  # V* of the union: meniscus_volume(C*, r), summed in order
        v_star += _cap_volume(c_hi, radius[k], radius4[k], pi_6)
    if deficit >= v_star:  # np.where(active, C, C* where deficit >= V*, else 0)
        return c_hi
    if not (deficit > 0.0 and deficit < v_star):
        return 0.0
    for k in range(m):
        r4_sum += radius4[k]
    c = 8.0 * deficit / (PI * (r4_sum if r4_sum > 0.0 else 1.0))
    c = c_hi if c_hi < c else c  # np.minimum(c, c_hi)
    tol = 4e-16 * deficit * <double>(m if m > 1 else 1)
    x = c / c_hi
    th = <double>arcsin(1.0 if 1.0 < x else x)
    lo, hi = 0.0, half_pi
    ci = c_hi * <double>sin(th)
    for it in range(max_iter):
        v = 0.0
        dv = 0.0
        for k in range(m):  # _volume_and_slope, the parts (0.5 r, (pi/6) r^4, 0.25 r^2)
            r = radius[k]
            x = ci * (0.5 * r)
            x = 1.0 if 1.0 < x else x
            s = sqrt((1.0 - x) * (1.0 + x))
            one_s = 1.0 + s
            shape = (2.0 + s) / (one_s * one_s)
            v += (pi_6 * radius4[k]) * ci * shape
            dv += (pi_6 * radius4[k]) * (shape + ci * (3.0 + s) / (one_s * one_s * one_s)
                                         * (ci * (0.25 * (r * r))) / s)
        f = v - deficit
        going = not fabs(f) <= tol
        if not going:
            break
        df = dv * (c_hi * <double>cos(th))
        if f <= 0.0:
            lo = th
        if f > 0.0:
            hi = th
        step = th - f / df
        th_new = 0.5 * (lo + hi) if (not isfinite(step) or step <= lo or step >= hi) else step
        narrow = hi - lo <= rtol
        if narrow:
            th = 0.5 * (lo + hi)
            ci = c_hi * <double>sin(th)
            break
        th = th_new
        ci = c_hi * <double>sin(th)
    return ci


cdef double _pairwise(const double *a, Py_ssize_t n) noexcept:
    """NumPy's pairwise sum of a[0:n] (its float64 add.reduce loop: up to 7 values in turn,
    up to 128 in eight running sums added pairwise, and halves, a multiple of 8 long,
    above); np.sum of a contiguous array is 0.0 + this."""
    cdef Py_ssize_t i, j, n2
    cdef double res
    cdef double r[8]
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        for j in range(8):
            r[j] = a[j]
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += a[i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a, n2) + _pairwise(a + n2, n - n2)


def live_sum(alive_a, values_a):
    """``values[alive].sum()`` (np.sum's number bit for bit: 0.0 plus NumPy's pairwise sum
    of the live ids' values, in id order); one value per cluster id."""
    cdef const uint8_t *alive = _u8(alive_a, "alive")
    cdef const double *values = _f64(values_a, "values")
    cdef Py_ssize_t c, n = 0, n_ids = _n(alive_a)
    if _n(values_a) != n_ids:
        raise ValueError("live_sum: one value per cluster id is needed")
    cdef cnp.npy_intp size = n_ids
    gathered_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_FLOAT64, 0)
    cdef double *gathered = <double *>cnp.PyArray_DATA(gathered_a)
    for c in range(n_ids):
        if alive[c]:
            gathered[n] = values[c]
            n += 1
    return 0.0 + _pairwise(gathered, n)


def live_liquid(alive_a, n_pores_a, deficit_a, double pore_volume):
    """The liquid volume of the live clusters, ``(n_pores[alive] * pore_volume -
    deficit[alive]).sum()`` (m^3; np.sum's number bit for bit, as :func:`live_sum`)."""
    cdef const uint8_t *alive = _u8(alive_a, "alive")
    cdef const int64_t *n_pores = _i64(n_pores_a, "n_pores")
    cdef const double *deficit = _f64(deficit_a, "deficit")
    cdef Py_ssize_t c, n = 0, n_ids = _n(alive_a)
    if _n(n_pores_a) != n_ids or _n(deficit_a) != n_ids:
        raise ValueError("live_liquid: one value per cluster id is needed")
    cdef cnp.npy_intp size = n_ids
    gathered_a = cnp.PyArray_EMPTY(1, &size, cnp.NPY_FLOAT64, 0)
    cdef double *gathered = <double *>cnp.PyArray_DATA(gathered_a)
    for c in range(n_ids):
        if alive[c]:
            gathered[n] = <double>n_pores[c] * pore_volume - deficit[c]
            n += 1
    return 0.0 + _pairwise(gathered, n)


def count_alive(alive_a):
    """How many cluster ids are alive (``int(alive.sum())``)."""
    cdef const uint8_t *alive = _u8(alive_a, "alive")
    cdef Py_ssize_t c, n = 0
    for c in range(_n(alive_a)):
        n += alive[c] != 0
    return n


#: parts of one split at most (the ring test gives one seed per liquid neighbour: <= 4)
cdef enum:
    _MAX_PARTS = 8


def split_flood(cluster_a, int64_t c, seeds_a, Py_ssize_t ny, Py_ssize_t nx,
                Py_ssize_t capacity, members_a, counts_a):
    """DryingModel._split's flood: the parts of cluster ``c`` flooded from ``seeds`` (flat
    pores, one a part, 2 to 8 of them) in turn, one pore of each part a round in the
    parts' order, through the 4-neighbours (up, down, left, right) of each pore taken in
    the order it was reached, until all but one are complete. Each flooded pore of part k
    gets -2 - k in ``cluster`` (the flat lattice of cluster ids, ny x nx); part k's pores,
    in the order reached, are ``members[k * capacity:][:counts[k]]`` (``capacity``: at
    least the pores of c). Returns the part left unfinished (its pores so far are
    marked too)."""
    cdef int64_t *flat = _i64_out(cluster_a, "cluster")
    cdef const int64_t *seeds = _i64(seeds_a, "seeds")
    cdef int64_t *members = _i64_out(members_a, "members")
    cdef int64_t *counts = _i64_out(counts_a, "counts")
    cdef Py_ssize_t n_parts = _n(seeds_a), k, a, b, n_going, n_round, p, q, j, i, side
    cdef Py_ssize_t head[_MAX_PARTS]
    cdef Py_ssize_t going[_MAX_PARTS]
    cdef Py_ssize_t turn[_MAX_PARTS]
    cdef bint inside
    if not 2 <= n_parts <= _MAX_PARTS:
        raise ValueError(f"split_flood: {n_parts} seeds, 2 to {_MAX_PARTS} allowed")
    if (_n(cluster_a) < ny * nx or _n(counts_a) < n_parts
            or _n(members_a) < n_parts * capacity or capacity < 1):
        raise ValueError("split_flood: cluster, members or counts too short")
    for k in range(n_parts):
        p = seeds[k]
        if not 0 <= p < ny * nx or flat[p] != c:
            raise ValueError(f"split_flood: seed {p} is not a pore of cluster {c}")
        flat[p] = -2 - k
        members[k * capacity] = p
        counts[k] = 1
        head[k] = 0
        going[k] = k
    n_going = n_parts
    while n_going > 1:
        n_round = n_going  # the parts going at the round's start, in order
        for a in range(n_round):
            turn[a] = going[a]
        for a in range(n_round):
            k = turn[a]
            if head[k] == counts[k]:  # part k is complete
                b = 0
                while going[b] != k:
                    b += 1
                while b + 1 < n_going:
                    going[b] = going[b + 1]
                    b += 1
                n_going -= 1
                if n_going == 1:
                    break
                continue
            p = members[k * capacity + head[k]]
            head[k] += 1
            j, i = p // nx, p % nx
            for side in range(4):
                if side == 0:
                    q, inside = p - nx, j > 0
                elif side == 1:
                    q, inside = p + nx, j < ny - 1
                elif side == 2:
                    q, inside = p - 1, i > 0
                else:
                    q, inside = p + 1, i < nx - 1
                if inside and flat[q] == c:
                    if counts[k] == capacity:
                        raise ValueError("split_flood: a part outgrew the capacity")
                    flat[q] = -2 - k
                    members[k * capacity + counts[k]] = q
                    counts[k] += 1
    return going[0]
