import json

import pytest

from latentpi_lite import reproduce


def test_parse_only_keeps_run_order_and_rejects_unknown_names():
    valid = ["notebook01", "table_1a", "fig2"]
    assert reproduce.parse_only(None, valid) == valid
    assert reproduce.parse_only("fig2, notebook01", valid) == ["notebook01", "fig2"]
    with pytest.raises(ValueError, match=r"unknown name\(s\) \['table9'\].*valid names: notebook01, table_1a, fig2"):
        reproduce.parse_only("table9", valid)


def test_unknown_stage_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        reproduce.main(["reproduce", "--only", "nope"])
    assert exit_info.value.code == 2
    assert "valid names: notebook01" in capsys.readouterr().err


def test_reproduce_notebook01_writes_figures_with_provenance(tmp_path, monkeypatch):
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path))
    assert reproduce.main(["reproduce", "--profile", "quick", "--only", "notebook01"]) == 0
    figures = sorted(tmp_path.glob("01_*.png"))
    assert figures, "notebook01 stage wrote no 01_*.png"
    for figure in figures:
        record = json.loads((tmp_path / (figure.name + ".provenance.json")).read_text())
        assert record["command"].startswith("python -m latentpi_lite reproduce")
        assert record["profile"] == "quick"
    run = json.loads((tmp_path / "reproduce_run.provenance.json").read_text())
    assert set(run["stage_wall_time_s"]) == {"notebook01"}
