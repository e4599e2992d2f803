"""Step (v) of the event loop: pore pressures -> particle forces -> overlaps -> throat radii.

Built only for deformable scenes (``mechanics.model`` other than ``"rigid"``); a rigid
scene constructs none of this. After each invasion the drying model's new pressures
(stage iv) are handed to the selected solver, the new contact overlaps change the throat
radii (Eq. 7 or the exact window geometry), and stage (ii) of the next pass re-checks every
cluster against its new critical deficit, so deformation-triggered invasions happen at the
same time. :class:`MechanicsCoupling` implements :class:`netmodel.drying.Coupling`.
"""

from __future__ import annotations

import numpy as np

from .errors import SolverError
from .medium import Medium
from .mechanics import Lattice, make_solver, tangent_min_eigenvalue_over_K, update_throat_radii
from .mechanics.newton2d import potential_energy
from .mechanics.solvers import finite_state


class MechanicsFailure(SolverError):
    """A mechanics solver failed or produced a non-finite state; the run stops and says so.

    ``result``: the partial result, when the caller has one (mechanics-only runs)."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


#: what numerical libraries raise when a solve breaks down (a singular matrix, overflow)
SOLVER_ERRORS = (ArithmeticError, np.linalg.LinAlgError, RuntimeError)


def solve_or_fail(solver, pressure, model_name: str, where: str):
    """``solver.solve(pressure)``; a breakdown inside it becomes :class:`MechanicsFailure`."""
    try:
        return solver.solve(pressure)
    except SOLVER_ERRORS as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise MechanicsFailure(f"mechanics.model = {model_name!r} failed {where}: {detail}; "
                               f"try 'chain_exact', more mechanics.substeps, or a stiffer "
                               f"grains.young_modulus") from None


def lattice_from_scene(scene: dict) -> Lattice:
    """The mechanics lattice of a resolved scene (its :class:`~netmodel.medium.Medium`)."""
    return Medium.from_scene(scene).lattice()


def solver_from_scene(scene: dict, lattice: Lattice):
    mech = scene["mechanics"]
    model = mech["model"]
    options: dict = {}
    if model in ("paper", "chain_exact"):
        options["kernel"] = mech["kernels"]
    if model == "paper":
        options["substeps"] = mech["substeps"]
        options["linear_range"] = mech["linear_range"]
    elif model == "newton_2d":
        options["tolerance"] = mech["tolerance"]
        options["max_iterations"] = mech["max_iterations"]
        options["branches"] = mech["branches"]
    return make_solver(model, lattice, **options)


#: particles displaced more than this many radii have left the lattice the model assumes
#: (small displacements, fixed neighbours); such events are counted and reported
LARGE_DISPLACEMENT = 0.5

#: per-event series written under /series (row 0 is the pre-stressed initial state)
SERIES = ("open_contacts", "max_displacement_over_R", "mechanics_fallbacks",
          "clipped_throats", "mechanics_converged", "mechanics_residual")


class MechanicsCoupling:
    """Two-way coupling of a :class:`~netmodel.drying.DryingModel` with a mechanics solver."""

    LARGE_DISPLACEMENT = LARGE_DISPLACEMENT

    def __init__(self, scene: dict):
        self.scene = scene
        self.lattice = lattice_from_scene(scene)
        self.solver = solver_from_scene(scene, self.lattice)
        #: the compiled kernels the solver runs (:mod:`netmodel.kernels`), also used for
        #: the aperture rule and the engine's curvatures; None: NumPy throughout
        self.kernels = getattr(self.solver, "kernels", None)
        self.name = self.model_name = scene["mechanics"]["model"]
        self.aperture = scene["mechanics"]["aperture"]
        self.min_radius = scene["mechanics"]["min_throat_radius"]
        h, v = self.lattice.initial_overlaps()
        self.overlap_horizontal, self.overlap_vertical = h.copy(), v.copy()
        self.displacement = np.zeros(self.lattice.particle_shape)
        self.pressure = np.zeros(self.lattice.pore_shape)  #: Pa, the loads of that state
        lam0 = energy0 = np.nan
        if self.model_name == "newton_2d":
            lam0 = tangent_min_eigenvalue_over_K(self.lattice)  # the pre-stressed state
            energy0 = potential_energy(self.lattice, self.displacement,
                                       np.zeros(self.lattice.particle_shape))
        # per row: open contacts, max |u|/R, fallbacks, clipped throats, converged, residual,
        # min eigenvalue / K, branches found, potential energy (J)
        self.rows: list[tuple] = [(0, 0.0, 0, 0, True, 0.0, lam0, 0, energy0)]
        self.unstable_events = 0
        self.non_unique_events = 0
        self.unconverged_events = 0
        self.large_displacement_events = 0
        #: mechanics.coupling = "quasi_static": per event, the open contacts and max |u| / R
        #: of the grain state that decided it (the one committed just before the invasion;
        #: row 0 the pre-stressed state); None for "after_event"
        self.invasion_rows: list[tuple] | None = None
        self._invasion_large = False  #: the state committed for this event moved > 0.5 R
        if scene["mechanics"].get("coupling", "after_event") == "quasi_static":
            self.invasion_rows = [(0, 0.0)]

    def record_invasion_state(self, open_contacts: int, max_displacement_over_R: float) -> None:
        """The grain state that decides the coming event (quasi_static; see invasion_rows)."""
        self.invasion_rows.append((int(open_contacts), float(max_displacement_over_R)))
        self._invasion_large = max_displacement_over_R > LARGE_DISPLACEMENT

    def aperture_args(self, model) -> dict:
        """The aperture rule's settings and reference state (keyword arguments of
        :func:`~netmodel.mechanics.aperture.update_throat_radii`): from the last committed
        overlaps and the initial radii of ``model``."""
        return dict(mode=self.aperture, a=self.lattice.a, R=self.lattice.R,
                    previous_overlap_horizontal=self.overlap_horizontal,
                    previous_overlap_vertical=self.overlap_vertical,
                    initial_radius_vertical=model.throat_radius_initial_vertical,
                    initial_radius_horizontal=model.throat_radius_initial_horizontal,
                    initial_overlap=self.lattice.h0, min_radius=self.min_radius)

    def _finite(self, res) -> bool:
        """Is every displacement and overlap of ``res`` finite? A chain solver says so of
        the state it published (``res.finite``, found while building it), which is taken
        when ``res`` still holds that state's arrays; otherwise every value is checked."""
        state = getattr(self.solver, "state", None)
        if res.finite is not None and state is not None \
                and res.displacement is state.displacement \
                and res.overlap_horizontal is state.overlap_horizontal \
                and res.overlap_vertical is state.overlap_vertical:
            return res.finite
        return finite_state(res.displacement, res.overlap_horizontal, res.overlap_vertical)

    def deform(self, model, pressure: np.ndarray) -> None:
        """Solve the equilibrium under ``pressure`` (ny, nx) Pa; update ``model``'s radii.

        A non-finite solve keeps the last state, appends a row marked unconverged and
        raises :class:`MechanicsFailure`.
        """
        try:
            res = solve_or_fail(self.solver, pressure, self.model_name,
                                f"after event {len(self.rows)}")
        except MechanicsFailure:
            kept = self.rows[-1]
            self.rows.append((kept[0], kept[1], 0, 0, False, float("nan"), float("nan"), 0,
                              kept[8]))
            self.unconverged_events += 1
            raise
        if not self._finite(res):
            kept = self.rows[-1]
            self.rows.append((kept[0], kept[1], res.fallbacks, 0, False, float("nan"),
                              res.min_tangent_eigenvalue_over_K, 0, kept[8]))
            self.unconverged_events += 1
            raise MechanicsFailure(
                f"mechanics.model = {self.model_name!r} produced non-finite displacements "
                f"after event {len(self.rows) - 1}; try 'chain_exact' or more mechanics.substeps"
            )
        if not res.converged:
            # An unconverged iterate is no equilibrium: the grains and throats keep the last
            # converged state, and the event is flagged (/series/mechanics_converged).
            self.unconverged_events += 1
            self.unstable_events += int(not res.stable)
            kept = self.rows[-1]  # open contacts and max |u|/R of the state kept
            self.rows.append((kept[0], kept[1], res.fallbacks, 0, False, res.residual,
                              res.min_tangent_eigenvalue_over_K, 0, kept[8]))
            return
        self.large_displacement_events += int(res.max_displacement_over_R > LARGE_DISPLACEMENT
                                              or self._invasion_large)
        self._invasion_large = False
        kernels = self.kernels
        if kernels is not None and self.aperture == "eq7":  # the same arithmetic, compiled
            s = model.state
            clipped = kernels.eq7_update_throats(
                s.throat_radius_vertical, res.overlap_horizontal, self.overlap_horizontal,
                s.throat_radius_horizontal, res.overlap_vertical, self.overlap_vertical,
                self.lattice.a, self.min_radius)
        else:
            clipped = update_throat_radii(
                model.state.throat_radius_vertical, model.state.throat_radius_horizontal,
                res.overlap_horizontal, res.overlap_vertical, **self.aperture_args(model))
        self.overlap_horizontal = res.overlap_horizontal
        self.overlap_vertical = res.overlap_vertical
        self.displacement = res.displacement
        self.pressure = pressure
        self.unstable_events += int(not res.stable)
        self.non_unique_events += int(res.branches >= 2)
        self.rows.append((res.open_contacts, res.max_displacement_over_R, res.fallbacks,
                          clipped, bool(res.converged), res.residual,
                          res.min_tangent_eigenvalue_over_K, res.branches, res.energy))

    #: the types of the columns of ``rows``
    _ROW_TYPES = (int, float, int, int, bool, float, float, int, float)
    _COUNTERS = ("unstable_events", "unconverged_events", "large_displacement_events",
                 "non_unique_events")

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The coupling's evolving state (the solver's included), for a resumed run."""
        from .result import nest

        out = nest("solver", self.solver.checkpoint())
        out.update({name: np.array(value) for name, value in self.fields().items()})
        out["rows"] = np.array(self.rows, dtype=float)
        out["counters"] = np.array([getattr(self, n) for n in self._COUNTERS], dtype=np.int64)
        if self.invasion_rows is not None:
            out["invasion_rows"] = np.array(self.invasion_rows, dtype=float)
        return out

    def restore(self, state: dict[str, np.ndarray]) -> None:
        from .result import part

        self.solver.restore(part("solver", state))
        self.displacement = np.array(state["displacement"])
        self.overlap_horizontal = np.array(state["overlap_horizontal"])
        self.overlap_vertical = np.array(state["overlap_vertical"])
        self.pressure = np.array(state["pressure"])
        self.rows = [tuple(t(v) for t, v in zip(self._ROW_TYPES, row))
                     for row in state["rows"].tolist()]
        for name, value in zip(self._COUNTERS, state["counters"].tolist()):
            setattr(self, name, int(value))
        if self.invasion_rows is not None:
            self.invasion_rows = [(int(o), float(u)) for o, u in state["invasion_rows"].tolist()]

    def fields(self) -> dict[str, np.ndarray]:
        """Current mechanics fields, named as in the result file (``/mechanics/...``).

        ``pressure`` is the pore pressure (Pa) this state is the equilibrium of: the one
        computed right after the last event. Between events the liquid pressures keep
        changing with evaporation while the grains stay put until the next event (step v),
        so a saturation snapshot's ``pressure`` generally differs from its
        ``mechanics/pressure``.
        """
        return {
            "displacement": self.displacement.copy(),
            "overlap_horizontal": self.overlap_horizontal.copy(),
            "overlap_vertical": self.overlap_vertical.copy(),
            "pressure": self.pressure.copy(),
        }

    def flags(self) -> dict[str, float | int]:
        """Run-level counts of events where the mechanics says it is not to be trusted."""
        out = {"unconverged_events": self.unconverged_events,
               "unstable_events": self.unstable_events,
               "large_displacement_events": self.large_displacement_events,
               "large_displacement_over_R": self.LARGE_DISPLACEMENT}
        if self.model_name == "newton_2d":
            out["non_unique_events"] = self.non_unique_events
        return out

    def warnings(self) -> list[str]:
        """One line per validity concern of the run so far (for the CLI's stderr)."""
        out = []
        if self.unstable_events or self.unconverged_events:
            out.append(
                f"mechanics.model = {self.model_name!r}: {self.unconverged_events} events did "
                f"not converge (their grains kept the last converged state), "
                f"{self.unstable_events} had a tangent that is not positive definite (see "
                f"/series/mechanics_converged and /series/min_tangent_eigenvalue_over_K)")
        if self.non_unique_events:
            out.append(
                f"mechanics.model = 'newton_2d': after {self.non_unique_events} events the "
                f"equilibrium was not unique (two or more stable equilibria found; the "
                f"lowest-energy one was kept; see /series/mechanics_branches)")
        if self.large_displacement_events:
            out.append(
                f"{self.large_displacement_events} events moved a particle more than "
                f"{LARGE_DISPLACEMENT} R, outside the small-displacement lattice the mechanics "
                f"assumes (see /series/max_displacement_over_R)")
        return out

    def snapshot_fields(self, model) -> dict[str, np.ndarray]:
        out = {f"mechanics/{k}": v for k, v in self.fields().items()}
        out["throat_radius_vertical"] = model.throat_radius_vertical.copy()
        out["throat_radius_horizontal"] = model.throat_radius_horizontal.copy()
        return out

    def series(self, n_rows: int) -> dict[str, np.ndarray]:
        """Per-event mechanics series, truncated to the drying series' ``n_rows``."""
        rows = self.rows[:n_rows]
        cols = list(zip(*rows))
        out = {
            "open_contacts": np.array(cols[0], dtype=np.int64),
            "max_displacement_over_R": np.array(cols[1], dtype=float),
            "mechanics_fallbacks": np.array(cols[2], dtype=np.int64),
            "clipped_throats": np.array(cols[3], dtype=np.int64),
            "mechanics_converged": np.array(cols[4], dtype=bool),
            "mechanics_residual": np.array(cols[5], dtype=float),
        }
        if self.invasion_rows is not None:
            rows = self.invasion_rows[:n_rows]
            out["open_contacts_at_invasion"] = np.array([r[0] for r in rows], dtype=np.int64)
            out["max_displacement_over_R_at_invasion"] = np.array([r[1] for r in rows],
                                                                  dtype=float)
        if self.model_name == "newton_2d":
            out["min_tangent_eigenvalue_over_K"] = np.array(cols[6], dtype=float)
            out["mechanics_branches"] = np.array(cols[7], dtype=np.int64)
            out["mechanics_energy"] = np.array(cols[8], dtype=float)
        return out
