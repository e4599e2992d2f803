"""The stability study's case verdict combines netmodel's own flags with the DEM: its status
(converged / buckled / not converged) and the case model's error against it.

The rules are validation.report.VERDICT_RULES; these tests drive validation.report.verdict
with a clean run summary and stand-in DEM files carrying exactly the attributes dem_check
writes, then with the real eps0 = 0.001 case of the published report (12 x 12 pores, where
newton_2d is 111 % off a converged YADE lattice and the page said "ok").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest

from val_helpers import PUBLISHED
from validation.inputs import open_input
from validation.metrics import case_summary
from validation.report import (NEWTON_DEM_TOL, VERDICT_RULES, VERDICTS, dem_sources,
                               verdict)


class FakeDem:
    """The part of an H5Input of kind dem_run that the verdict reads: group attributes."""

    def __init__(self, groups: dict):
        self.groups = groups

    def has(self, name):
        return name in self.groups

    def attrs(self, name="/"):
        return dict(self.groups.get(name, {}))


@dataclass
class FakeCase:
    name: str = "case"
    model: str = "newton_2d"
    group: str = "eps0"
    description: str = "eps0=0.001"
    status: str = "finished"
    error: str = ""
    dem: object = None
    dem_command: str = ""
    dem_status: str = ""
    dem_error: str = ""
    info: dict = field(default_factory=dict)


def clean_summary(**changes) -> dict:
    """A case_summary of a run with nothing wrong: finished, balanced, no solver flag."""
    s = dict(complete=True, nonfinite=0, nonfinite_where=[], volume_balance=1e-15, S_min=0.4,
             S_monotone=True, t_monotone=True, unconverged=0, unstable_events=0,
             large_displacement_events=0, open_contact_events=0, open_contacts_max=0.0,
             non_unique_events=0, max_u_over_R=0.01)
    s.update(changes)
    return s


def converged_dem(**solvers) -> FakeDem:
    groups = {"dem": dict(status="converged", max_disp_over_R=0.04, energy=-1.716642e-14,
                          model_residual=1e-11, model_min_eigenvalue_over_K=0.008)}
    for name, attrs in solvers.items():
        groups[f"netmodel/{name}"] = attrs
    return FakeDem(groups)


NEWTON_OK = dict(lattice_displacement_max=2e-11, converged=True, stable=True,
                 energy=-1.716642e-14, other_branch_energy=math.nan)


def test_every_verdict_has_a_written_rule_with_its_threshold():
    assert [v for v, _ in VERDICT_RULES] == list(VERDICTS)
    rules = dict(VERDICT_RULES)
    assert f"{NEWTON_DEM_TOL:g}" in rules["DISAGREES"] and "a_max" in rules["DISAGREES"]


def test_clean_case_agreeing_with_the_dem_is_ok():
    case = FakeCase(dem=converged_dem(newton_2d=NEWTON_OK))
    assert verdict(case, clean_summary()) == ("ok", "")


def test_newton_2d_off_a_converged_dem_without_a_second_equilibrium_disagrees():
    """The published eps0 0.001 numbers: 111 % off, and no energy to say why (an old file)."""
    off = dict(NEWTON_OK, lattice_displacement_max=1.11, energy=math.nan)
    v, why = verdict(FakeCase(dem=converged_dem(newton_2d=off)), clean_summary())
    assert v == "DISAGREES" and "1.11" in why


def test_newton_2d_on_another_stable_branch_is_non_unique_with_both_energies():
    """Both states are stable equilibria of the same equations: report the two branches and
    their energies, and say that YADE's is the other branch newton_2d found."""
    off = dict(NEWTON_OK, lattice_displacement_max=1.1, energy=-1.716642e-14,
               other_branch_energy=-1.716341e-14)
    dem = converged_dem(newton_2d=off)
    dem.groups["dem"]["energy"] = -1.716341e-14
    v, why = verdict(FakeCase(dem=dem), clean_summary())
    assert v == "NON-UNIQUE"
    assert "-1.716642e-14 J (newton_2d)" in why and "-1.716341e-14 J (YADE)" in why
    assert "newton_2d's is the lower" in why and "other branch" in why
    # not the same conclusion if the DEM state is no stable equilibrium of the model
    dem.groups["dem"]["model_min_eigenvalue_over_K"] = -0.01
    assert verdict(FakeCase(dem=dem), clean_summary())[0] == "DISAGREES"


def test_newton_2d_threshold_sits_between_agreement_and_another_branch():
    """Just below the tolerance the DEM agrees, just above it does not."""
    for err, expected in ((0.5 * NEWTON_DEM_TOL, "ok"), (2 * NEWTON_DEM_TOL, "DISAGREES")):
        attrs = dict(NEWTON_OK, lattice_displacement_max=err, energy=math.nan)
        assert verdict(FakeCase(dem=converged_dem(newton_2d=attrs)), clean_summary())[0] == \
            expected


@pytest.mark.parametrize("l2, bound, expected", [(0.06, 0.65, "ok"), (1.22, 0.04, "DISAGREES")])
def test_chain_model_against_its_kinematic_bound(l2, bound, expected):
    """paper / chain_exact may differ from the lattice by the transverse stiffness they omit
    (first-order bound a_max + their own Taylor error), not more."""
    dem = converged_dem(paper_s1=dict(lattice_displacement_max=0.1, lattice_displacement_l2=l2,
                                      lattice_kinematic_bound=bound))
    v, why = verdict(FakeCase(model="paper", dem=dem), clean_summary())
    assert v == expected
    if expected != "ok":
        assert f"{bound:.3g}" in why


def test_buckled_dem_is_never_ok_and_names_its_criterion():
    dem = FakeDem({"dem": dict(status="buckled", buckling_criterion="converged_off_lattice",
                               max_disp_over_R=0.76)})
    for model in ("paper", "chain_exact", "newton_2d"):
        v, why = verdict(FakeCase(model=model, dem=dem), clean_summary())
        assert v == "DEM BUCKLED" and "converged_off_lattice" in why


def test_unconverged_or_missing_dem_is_unchecked():
    dem = FakeDem({"dem": dict(status="not_converged", max_disp_over_R=0.1)})
    assert verdict(FakeCase(dem=dem), clean_summary())[0] == "UNCHECKED"
    asked = FakeCase(dem_command="python -m dem_check run ...", dem_status="timeout")
    assert verdict(asked, clean_summary())[0] == "UNCHECKED"


def test_own_flags_still_count_and_the_most_severe_verdict_wins():
    dem = FakeDem({"dem": dict(status="buckled", buckling_criterion="runaway",
                               max_disp_over_R=2.0)})
    v, why = verdict(FakeCase(dem=dem), clean_summary(unconverged=3, open_contact_events=2,
                                                      open_contacts_max=5.0))
    assert v == "DEM BUCKLED"
    assert "runaway" in why and "3 events not converged" in why and "open contacts" in why
    assert verdict(FakeCase(), clean_summary(open_contact_events=1, open_contacts_max=3.0))[0] \
        == "FLAGGED"
    assert verdict(FakeCase(), clean_summary(non_unique_events=2))[0] == "NON-UNIQUE"


def test_a_case_without_its_own_dem_uses_its_parameter_points():
    paper = FakeCase(name="p", model="paper", dem=FakeDem(
        {"dem": dict(status="buckled", buckling_criterion="runaway", max_disp_over_R=2.0)}))
    newton = FakeCase(name="n", model="newton_2d")
    other = FakeCase(name="o", model="newton_2d", description="eps0=0.05")
    sources = dem_sources([paper, newton, other])
    assert sources["n"] == (paper.dem, False) and "o" not in sources
    v, why = verdict(newton, clean_summary(), sources["n"])
    assert v == "DEM BUCKLED" and "paper run's load" in why


@pytest.mark.skipif(not (PUBLISHED / "data" / "stability.json").exists(),
                    reason="reports/default/ not built")
def test_published_eps0_cases_are_not_ok():
    """The published study's files (inputs here, not expected values): at eps0 0.001 the
    DEM converged and newton_2d is 111 % off it; at eps0 0.05 and 0.2 the DEM buckled. The
    old verdict said "ok" for the paper cases of all three."""
    m = open_input(PUBLISHED / "data" / "stability.json")
    try:
        cases = {c.name: c for c in m.cases}
        sources = dem_sources(m.cases)
        for name in ("eps0_0.001_paper", "eps0_0.001_newton_2d", "eps0_0.05_paper",
                     "eps0_0.2_paper"):
            c = cases[name]
            v, why = verdict(c, case_summary(c.result), sources.get(name))
            assert v != "ok", name
        c = cases["eps0_0.001_newton_2d"]
        v, why = verdict(c, case_summary(c.result), sources[c.name])
        assert "of max |u_DEM| off the converged YADE lattice" in why
        for name in ("eps0_0.05_paper", "eps0_0.2_paper"):
            c = cases[name]
            assert verdict(c, case_summary(c.result), sources[name])[0] == "DEM BUCKLED"
    finally:
        m.close()
