"""The ensemble script: one row per model and eps0, statistics over the seeds."""

from validation.ensemble import main


def test_ensemble_prints_mean_and_standard_error(capsys):
    assert main(["--n", "8", "--seeds", "3", "--eps0", "0.05", "0.01"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert rows[0].startswith("8 x 8, lambda 0.1, seeds 0..2")
    body = rows[2:]
    assert [r.split()[0] for r in body] == ["rigid", "paper", "paper"]
    assert all(r.count("+-") == 3 for r in body)
