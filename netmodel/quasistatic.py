"""``mechanics.coupling = "quasi_static"``: the deformation that decides an invasion is the
one at the pressure where it happens.

The paper's step (v) moves the grains once per event, under the pressures just after it,
and "the updated pore network is then used to determine the critical invasion pressure
and location at the next time step" (§2.1, ``"after_event"``, the default). Between two
events, though, every cluster's curvature keeps rising with evaporation, so the capillary
loads on the grains keep growing. With ``"quasi_static"`` the grains follow them: before
stage (ii) the engine finds the state at the next invasion, in which

- the invading cluster k sits at its critical curvature C_k = 2 / r_max,k(C) with the
  radii r(C) of the mechanical equilibrium under that very pressure field (its critical
  deficit V*_k is evaluated with those radii too, Eq. 3),
- every other cluster c has evaporated for the same time dt (dV_c + Q_c dt) and sits at
  the curvature that deficit gives with the same radii,
- k and dt are those of the first cluster to reach its threshold under those radii.

It is found in two nested loops. Inner (:meth:`QuasiStatic._at`), at a trial time step
dt: curvatures from the deficits dV_c + Q_c dt (Eq. 3 with the current radii) -> pore
pressures -> mechanics, re-solved from the grain state committed after the last event ->
radii (Eq. 7 or the exact window), until no curvature moves by more than
:data:`QUASI_STATIC_CURVATURE_RTOL`; the map contracts by d ln r / d ln C, about 2e-3 at
eps0 = 0.05. Outer (:meth:`QuasiStatic._root`): the time left to the first threshold,
min_c (threshold_c(r) - deficit_c) / Q_c, as a function of dt, bracketed from dt = 0 (no
cluster critical) and closed by Illinois regula falsi to :data:`QUASI_STATIC_TIME_RTOL`.
(A plain fixed point on dt and the curvatures together was tried first and cycled at
20 x 20: a small cluster's time to invasion is a small difference of volumes, so the loads
of a big, fast-evaporating neighbour feed back into it strongly.) The state at the upper end of the bracket is committed
(grains, overlaps, radii) and stage (ii) then advances time to it with the ordinary rule,
so a scene whose deformation leaves the radii unchanged (``mechanics.model = "rigid"``,
which builds none of this, or a one-column medium, whose throats cross only wall-to-wall
chains) gives bit for bit the ``"after_event"`` event sequence. The post-event solve of
step (v) follows as usual, from the committed state (for ``paper``: one increment from it).

The evaporation rates of an interval stay those of the pattern and radii just after the
last event (step i); only the invasion threshold follows the deformation. A burst (a
cluster already at or past its threshold) takes no time and moves no grains. A run where
either loop does not settle within :data:`QUASI_STATIC_MAX_TRIALS` iterations stops with
one line saying so (the solver state is restored first, so the partial result is the
state after the last event). ``newton_2d`` is refused by the scene checker: where contacts
open its equilibrium need not be unique, so r(C) is not a function of C. Cost: 11-16
mechanics solves per event at 20 x 20 (``benchmarks/coupling_options.py``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .coupling import MechanicsFailure, solve_or_fail
from .drying import Pattern, critical_clusters, time_to_thresholds
from .mechanics import updated_throat_radii

#: inner fixed point (the grains at a given time): converged when no cluster's curvature
#: changed by more than this fraction between two mechanics solves. The map contracts by
#: about d ln r / d ln C ~ 2e-3 (eps0 = 0.05), so the radii are then within ~1e-13 of
#: the equilibrium at that curvature (rounding-level, not a user-facing approximation)
QUASI_STATIC_CURVATURE_RTOL = 1e-10

#: outer root (the time of the invasion): the bracket [lo, hi] on the time step, in which
#: no cluster is critical at lo and one is at hi, is closed to this fraction of hi; the
#: committed grains are those at hi, the event then happens at the time stage (ii) gives
#: with their radii, hi + (time left at hi) <= hi, within this tolerance of the root
QUASI_STATIC_TIME_RTOL = 1e-10

#: mechanics solves per inner fixed point, and time evaluations per event, before the run
#: stops with one line (at 20 x 20, eps0 = 0.05: the inner point took 1-5 solves, warm
#: started from the previous trial, the root 1-19 evaluations, mostly 4-6)
QUASI_STATIC_MAX_TRIALS = 100


class _State:
    """The grains and clusters at one trial time step ``dt`` (s) after the last event."""

    def __init__(self, dt, time_left, cluster, radius, vertical, horizontal, res, pressure):
        self.dt = dt                  #: s
        self.time_left = time_left    #: s, min_c (threshold_c - deficit_c) / Q_c; <= 0: an event
        self.cluster = cluster        #: the cluster that minimises it
        self.radius = radius          #: m, per throat
        self.vertical, self.horizontal = vertical, horizontal  #: m, the radius arrays
        self.res = res                #: the MechanicsResult (None: no solve made)
        self.pressure = pressure      #: Pa, the loads of ``res``


class QuasiStatic:
    """The pre-stage of (ii) for ``mechanics.coupling = "quasi_static"`` (see the module)."""

    def __init__(self):
        self.trials = 0  #: mechanics solves made so far (cost only)

    def settle(self, model, pattern: Pattern, q: np.ndarray) -> Pattern:
        """Move the grains of ``model`` to the equilibrium at its next invasion; return
        the pattern with the radii of that state (``pattern`` itself for a burst, or when
        nothing moves). The coupling records the open contacts and max |u| / R of the
        state that decides the event (``/series/..._at_invasion``)."""
        coupling = model.coupling
        kept = coupling.rows[-1]  # the grains as the last event left them
        out, res = self._settle(model, pattern, q)
        if res is None:
            coupling.record_invasion_state(kept[0], kept[1])
        else:
            coupling.record_invasion_state(res.open_contacts, res.max_displacement_over_R)
        return out

    def _settle(self, model, pattern, q):
        """(pattern, the committed MechanicsResult or None), see :meth:`settle`."""
        s = model.state
        m, owner = pattern
        if not s.alive.any():
            return pattern, None
        thresholds = model.invasion_thresholds(m, owner)
        if np.any(critical_clusters(s.alive, s.deficit, thresholds)):
            return pattern, None  # a burst: no time passes
        first = float(time_to_thresholds(s.alive, q, s.deficit, thresholds).min())
        if not np.isfinite(first):
            return pattern, None  # nothing evaporates: stage (ii) says so
        saved = model.coupling.solver.checkpoint()
        try:
            state = self._root(model, pattern, q, saved, first)
        except BaseException:
            model.coupling.solver.restore(saved)
            raise
        if state.res is None or np.array_equal(state.radius, model._radius):
            model.coupling.solver.restore(saved)  # nothing moves: after_event's state
            return pattern, None
        # commit the state at the invasion: grains, overlaps, radii (no series row: the
        # event's row is written by the post-event solve of step v). The solver holds the
        # state of the last solve, which may be another trial: solve hi's loads again.
        coupling = model.coupling
        coupling.solver.restore(saved)
        res = self._solve(model, state.pressure)
        coupling.overlap_horizontal = res.overlap_horizontal
        coupling.overlap_vertical = res.overlap_vertical
        coupling.displacement = res.displacement
        coupling.pressure = state.pressure
        s.throat_radius_vertical[...] = state.vertical
        s.throat_radius_horizontal[...] = state.horizontal
        model._radius = state.radius
        return model.pattern(), res

    def _root(self, model, pattern, q, saved, first) -> _State:
        """The state at the first time step where a cluster reaches its threshold."""
        lo, f_lo = 0.0, first
        x, hi_state, state = first, None, None
        for _ in range(QUASI_STATIC_MAX_TRIALS):  # bracket the root: find f(hi) <= 0
            state = self._at(model, pattern, q, saved, x, state)
            if state.res is None:
                return state
            if state.time_left <= 0.0:
                hi_state = state
                break
            step = state.time_left
            if f_lo > state.time_left:  # secant through (lo, f_lo), (x, f)
                step = state.time_left * (x - lo) / (f_lo - state.time_left)
            lo, f_lo = x, state.time_left
            x = x + max(step, state.time_left)
        if hi_state is None:
            raise self._unsettled(model, "time of the invasion")
        hi, f_hi = hi_state.dt, hi_state.time_left
        side = 0
        for _ in range(QUASI_STATIC_MAX_TRIALS):  # Illinois regula falsi on [lo, hi]
            if hi - lo <= QUASI_STATIC_TIME_RTOL * hi or -f_hi <= QUASI_STATIC_TIME_RTOL * hi:
                return hi_state
            x = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_lo != f_hi else 0.5 * (lo + hi)
            if not lo < x < hi:
                x = 0.5 * (lo + hi)
            state = self._at(model, pattern, q, saved, x, state)
            if state.time_left <= 0.0:
                hi, f_hi, hi_state = x, state.time_left, state
                if side == -1:
                    f_lo *= 0.5
                side = -1
            else:
                lo, f_lo = x, state.time_left
                if side == 1:
                    f_hi *= 0.5
                side = 1
        raise self._unsettled(model, "time of the invasion")

    def _at(self, model, pattern, q, saved, dt, start=None) -> _State:
        """Grains in equilibrium with the clusters ``dt`` (s) after the last event: a fixed
        point of curvatures (from the deficits, Eq. 3 with the current radii) -> pressures
        -> mechanics (from the saved state) -> radii. ``start``: a nearby state whose radii
        the iteration starts from (it changes the cost, not the answer beyond the
        tolerance)."""
        s, coupling = model.state, model.coupling
        m, owner = pattern
        deficit = np.where(s.alive, s.deficit + q * dt, s.deficit)
        radius, vertical, horizontal = model._radius, s.throat_radius_vertical, \
            s.throat_radius_horizontal
        if start is not None and start.res is not None:
            radius, vertical, horizontal = start.radius, start.vertical, start.horizontal
        res = pressure = None
        previous = None
        for _ in range(QUASI_STATIC_MAX_TRIALS + 1):
            curvature = model.curvatures_of(deficit, owner, radius[m.throat])
            if previous is not None:
                scale = np.maximum(np.abs(curvature), np.abs(previous))
                change = np.abs(curvature - previous)
                if np.all(change <= QUASI_STATIC_CURVATURE_RTOL * scale):
                    break
            previous = curvature
            p = model.pressures_of(curvature)
            coupling.solver.restore(saved)
            res, pressure = self._solve(model, p), p
            new = updated_throat_radii(
                s.throat_radius_vertical, s.throat_radius_horizontal,
                res.overlap_horizontal, res.overlap_vertical, **coupling.aperture_args(model))
            vertical, horizontal = new.vertical, new.horizontal
            radius = model.topology.radius(vertical, horizontal)
            if np.array_equal(radius, model._radius):
                return _State(dt, 0.0, -1, radius, vertical, horizontal, None, None)
        else:
            raise self._unsettled(model, "grains' equilibrium")
        mt = replace(m, radius=radius[m.throat])
        thresholds = model.invasion_thresholds(mt, owner, radius)
        left = time_to_thresholds(s.alive, q, deficit, thresholds)
        k = int(np.argmin(left))
        return _State(dt, float(left[k]), k, radius, vertical, horizontal, res, pressure)

    @staticmethod
    def _unsettled(model, what: str) -> MechanicsFailure:
        return MechanicsFailure(
            f"mechanics.coupling = 'quasi_static': the {what} did not settle in "
            f"{QUASI_STATIC_MAX_TRIALS} iterations after event {model.state.events}; use "
            f"mechanics.coupling = 'after_event' or a larger grains.eps0")

    def _solve(self, model, pressure):
        """One trial solve; a breakdown or unconverged state stops the run (restored)."""
        import time

        coupling, s = model.coupling, model.state
        t = time.perf_counter()
        try:
            res = solve_or_fail(coupling.solver, pressure, coupling.model_name,
                                f"in a quasi-static trial after event {s.events}")
        finally:
            s.mechanics_seconds += time.perf_counter() - t
        self.trials += 1
        if not res.converged or not (np.all(np.isfinite(res.overlap_horizontal))
                                     and np.all(np.isfinite(res.overlap_vertical))):
            raise MechanicsFailure(
                f"mechanics.model = {coupling.model_name!r} did not converge in a "
                f"quasi-static trial after event {s.events}; use mechanics.coupling = "
                f"'after_event' or mechanics.model = 'chain_exact'")
        return res
