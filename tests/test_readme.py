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
    # run from the checkout, python -m finds the checkout's package before an installed
    # one: only an in-place install puts the compiled modules it builds there
    assert "pip install -e ." in run_cmd
    assert "pytest" in test_cmd
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci


def test_readme_key_table_is_current():
    assert keys_table() in (ROOT / "README.md").read_text()


def test_readme_result_tables_are_the_schema():
    from netmodel.schema import markdown_tables

    assert markdown_tables() in (ROOT / "README.md").read_text()


def test_readme_api_example_runs(tmp_path, monkeypatch):
    """The README's Python example runs as printed (in a scratch folder)."""
    text = (ROOT / "README.md").read_text()
    block = text.split("## Python API")[1].split("```python\n")[1].split("```")[0]
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert (tmp_path / "paper.h5").exists()
    assert namespace["paper"].complete and namespace["again"].breakthrough is not None
