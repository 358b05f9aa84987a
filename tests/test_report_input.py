"""caher-report's --profile checked before any hint repeats it: a typo gets the closest profile, never
``make ... PROFILE=<typo>``; a profile of one's own passes where the store holds its experiment."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.fast
def test_a_mistyped_profile_is_refused_with_the_closest_and_never_repeated_in_a_hint(tmp_path, capsys):
    from reports.cli import main

    assert main(["build", "--profile", "quik", "--tracking-uri", f"sqlite:///{tmp_path}/m.db",
                 "--out", str(tmp_path / "out")]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert len(err) == 1 and "did you mean quick?" in err[0] and "PROFILE=quik" not in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.fast
def test_a_profile_of_ones_own_passes_where_the_store_has_its_experiment(tmp_path):
    import mlflow

    from reports.cli import check_profile, parser

    uri = f"sqlite:///{tmp_path}/m.db"
    args = parser().parse_args(["build", "--profile", "mine", "--tracking-uri", uri])
    from reports.gather import ReportError

    with pytest.raises(ReportError, match="no such profile"):
        check_profile(args)
    mlflow.tracking.MlflowClient(uri).create_experiment("caher-mine")
    check_profile(args)  # its runs are in the store: not refused


@pytest.mark.fast
def test_a_profile_the_csvs_do_not_hold_names_the_ones_they_do(tmp_path, capsys):
    from reports.cli import main

    assert main(["build", "--from", str(ROOT / "reports/results/verdicts/table1/runs.csv"), "--profile", "verdict",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "did you mean verdicts?" in err and "PROFILE=" not in err, err
