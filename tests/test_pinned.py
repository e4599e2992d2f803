"""Pinned regression: small runs must reproduce the pre-refactor engine event by event.

Data: tests/data/pinned_runs.json, written by tests/data/make_pinned_runs.py with the
engine of commit bd455d4 (before the engine was rewritten as named stages on a RunState)
checked out on its own; its "derivation" field says how. Each run is
``DryingModel(resolve_scene(None, overrides)).run()`` on a 12-20 pore lattice: rigid runs
(lambda = 0 tie-break, disorder, a saturation stop) and coupled runs (paper at eps0 0.05,
0.02, 0.01 with opening contacts and fallbacks, chain_exact, paper with 4 substeps and
exact apertures).

How the data were checked: the file was regenerated from a clean export of bd455d4
(``git archive bd455d4``, imported from that tree, not from the working copy) and came
out identical. The values themselves are the old engine's output, not independent
physics; what makes them a test of physics is that they pin every rule at once: the
order of invasion (tie-breaks, critical states, splits and bursts), the cluster counts,
and the breakthrough figures, which integrate every rate and deficit of the run. The
hand derivations behind the rules are in tests/test_rules.py and tests/test_drying.py
(1 x N column, lambda = 0 tie-break).

Tolerances: the event sequences are integers and must be identical. The breakthrough
saturation, time and rate may move only by rounding, since a refactor may reorder
floating-point sums:

- rigid runs: rtol 1e-12. Rounding errors of ~1e-16 per operation over ~10^2 events;
  perturbing every cluster rate by 1 ulp moved these figures by at most 5e-16.
- coupled runs: rtol 1e-9. The mechanics feedback amplifies rounding: perturbing every
  cluster rate by a random 1 ulp (or 1e-15) per event, with the event sequences unchanged,
  moved the breakthrough figures of these runs by up to 8.6e-12 (1.3e-11), and swapping
  the vapour linear solver for one equal up to rounding moved them by 8.6e-12. 1e-9 leaves
  ~100x room for such changes; a change of physics changes the event sequences above, or
  moves these figures by orders of magnitude more.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from netmodel.drying import DryingModel
from netmodel.scene import resolve_scene

DATA = json.loads((Path(__file__).parent / "data" / "pinned_runs.json").read_text())
RUNS = {run["name"]: run for run in DATA["runs"]}


def test_pinned_data_says_where_it_comes_from():
    assert "bd455d4" in DATA["derivation"]
    assert len(RUNS) == len(DATA["runs"]) >= 9


@pytest.mark.parametrize("name", list(RUNS))
def test_pinned_run(name):
    pinned = RUNS[name]
    res = DryingModel(resolve_scene(None, pinned["overrides"])).run()
    s = res.series
    assert res.complete and res.stop_reason == pinned["stop_reason"]
    assert len(s["invaded_pore"]) - 1 == pinned["events"]
    assert [int(p) for p in s["invaded_pore"]] == pinned["invaded_pore"]
    assert [int(c) for c in s["cluster_count"]] == pinned["cluster_count"]
    for key in ("open_contacts", "mechanics_fallbacks"):
        if key in pinned:
            assert [int(v) for v in s[key]] == pinned[key], key
        else:
            assert key not in s, key  # a rigid run builds no mechanics
    rtol = 1e-9 if "open_contacts" in pinned else 1e-12  # coupled / rigid, see the docstring
    if pinned["breakthrough"] is None:
        assert res.breakthrough is None
    else:
        assert res.breakthrough is not None
        for key, value in pinned["breakthrough"].items():
            np.testing.assert_allclose(res.breakthrough[key], value, rtol=rtol, atol=0,
                                       err_msg=key)
