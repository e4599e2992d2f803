"""The README's promises: its commands are what CI runs, its key table is the code's."""

from pathlib import Path

from netmodel.scene import keys_table

ROOT = Path(__file__).resolve().parents[1]


def readme_commands():
    text = (ROOT / "README.md").read_text()
    blocks = text.split("```bash\n")[1:3]
    return [b.split("```")[0].strip() for b in blocks]


def test_ci_runs_the_readme_test_command():
    run_cmd, test_cmd = readme_commands()
    assert "python -m netmodel run" in run_cmd
    assert "pytest" in test_cmd
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci


def test_readme_key_table_is_current():
    assert keys_table() in (ROOT / "README.md").read_text()
