"""Rules for the tests themselves."""

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def test_every_approx_states_its_absolute_tolerance():
    """pytest.approx adds abs = 1e-12 unless told otherwise, even when rel is given: on SI
    quantities (a meniscus volume is ~1e-19 m^3, an overlap ~1e-7 m) that makes the
    assertion unable to fail. Every approx must say abs= (0 where only rel is meant)."""
    loose = []
    for path in TESTS.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr == "approx" \
                    and "abs" not in {k.arg for k in node.keywords}:
                loose.append(f"{path.relative_to(TESTS)}:{node.lineno}")
    assert not loose, loose
