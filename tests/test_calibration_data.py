"""The calibration results as package data (latentpi_lite/data/calibration.json): the values the
committed job records were keyed with, checked on read, written only when asked and refusing a
changed value unless told."""

import json
import shutil

import pytest

from latentpi_lite.experiments.fetchpush import calibrated
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import study_settings as tss
from latentpi_lite.tasks.fetchpush import evaluation as fetchpush_eval


def copy_of_calibration(tmp_path):
    return shutil.copy(calibrated.CALIBRATION_PATH, tmp_path / "calibration.json")


def test_the_file_holds_exactly_the_values_the_committed_records_were_keyed_with():
    data = calibrated.load()
    assert data.noise_levels == (0.0, 0.14, 0.26, 0.4, 0.54)
    assert data.n_train_demos == 3200 and isinstance(data.n_train_demos, int)
    assert data.action_weight == 100.0 and isinstance(data.action_weight, float)
    assert data.method_updates == (("bc", 8000), ("mdn", 8000), ("latent_p", 6000), ("latent_pi", 6000))
    assert tss.PINNED == {"evaluation.noise_levels": (0.0, 0.025, 0.05, 0.075, 0.1), "evaluation.n_test_episodes": 100,
                          "data.n_train_demos": 400, "data.n_validation_demos": 50, "model.action_weight": 10.0,
                          "train.max_epochs": 40, "train.patience": 40, "train.max_updates": 0,
                          "train.select_by": "action", "train.batch_size": 16, "train.schedule": "constant",
                          "train.warmup_fraction": 0.0, "train.precision": "fp32"}
    assert [type(v) for v in tss.PINNED.values()] == [tuple, int, int, int, float, int, int, int, str, int, str,
                                                       float, str]
    full = fs.sweep_settings("full")
    assert full.evaluation.noise_levels == data.noise_levels and full.model.action_weight == 100.0
    assert full.data.n_train_demos == 3200 and full.method_updates == fs.FULL_METHOD_UPDATES == data.method_updates
    assert fs.sweep_settings("paper").method_updates == ()
    assert not hasattr(fetchpush_eval, "NOISE_LEVELS")              # tasks take levels as arguments
    entries = json.loads(calibrated.CALIBRATION_PATH.read_text())["entries"]
    for name, entry in entries.items():                           # every value says where it came from
        assert {"stage", "rule", "figure", "records", "date_utc", "commit"} <= set(entry["provenance"]), name
    assert "pinned earlier recipe" in entries["training_study.pinned"]["provenance"]["stage"]
    assert entries["fetchpush.noise_levels"]["provenance"]["measured"]["bc_auc_over_clean"] == pytest.approx(0.669, abs=5e-4)


@pytest.mark.parametrize("name, value, match", [
    ("fetchpush.noise_levels", [0.0, 0.2, 0.1], "increase"),
    ("fetchpush.noise_levels", [0.1, 0.2], "start at 0"),
    ("fetchpush.noise_levels", [0.0, "0.1"], "finite numbers"),
    ("fetchpush.n_train_demos", 3200.0, "int >= 1"),
    ("fetchpush.n_train_demos", True, "int >= 1"),
    ("fetchpush.action_weight", -1.0, "> 0"),
    ("fetchpush.method_updates", [["bc", 8000], ["bc", 6000]], "distinct"),
    ("fetchpush.method_updates", [["gp", 8000]], "methods"),
    ("training_study.pinned", {"noise_levels": [0.0]}, "part.field"),
])
def test_a_malformed_file_names_its_path_and_entry(tmp_path, name, value, match):
    path = copy_of_calibration(tmp_path)
    data = json.loads(path.read_text())
    data["entries"][name]["value"] = value
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=match) as error:
        calibrated.load(path)
    assert str(path) in str(error.value) and repr(name) in str(error.value)
    with pytest.raises(ValueError, match="calibration file"):
        fs.sweep_settings("full", calibration_path=path)


def test_unreadable_or_incomplete_files_name_their_path(tmp_path):
    path = tmp_path / "calibration.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot be read as JSON") as error:
        calibrated.load(path)
    assert str(path) in str(error.value)
    data = json.loads(calibrated.CALIBRATION_PATH.read_text())
    del data["entries"]["fetchpush.action_weight"]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="missing \\['fetchpush.action_weight'\\]"):
        calibrated.load(path)


def test_writes_refuse_a_changed_value_unless_told_and_the_settings_read_it_back(tmp_path):
    path = copy_of_calibration(tmp_path)
    before = path.read_text()
    with pytest.raises(ValueError, match="refusing to change fetchpush.action_weight"):
        calibrated.write_values({"fetchpush.action_weight": 10.0}, {}, path=path)
    assert path.read_text() == before                              # nothing written
    with pytest.raises(ValueError, match="can write only"):
        calibrated.write_values({"training_study.pinned": {}}, {}, path=path, allow_change=True)
    calibrated.write_values({"fetchpush.action_weight": 100.0}, {"fetchpush.action_weight": {"stage": "test"}},
                            path=path)                             # the same value: provenance refreshed
    entry = json.loads(path.read_text())["entries"]["fetchpush.action_weight"]
    assert entry["value"] == 100.0 and entry["provenance"]["stage"] == "test" and "commit" in entry["provenance"]
    calibrated.write_values({"fetchpush.action_weight": 10.0, "fetchpush.noise_levels": (0.0, 0.1, 0.3)},
                            {"fetchpush.action_weight": {"stage": "test"}}, path=path, allow_change=True)
    settings = fs.sweep_settings("full", calibration_path=path)
    assert settings.model.action_weight == 10.0 and settings.evaluation.noise_levels == (0.0, 0.1, 0.3)
    assert fs.sweep_settings("full").model.action_weight == 100.0  # the package's file is untouched
    assert calibrated.CALIBRATION_PATH.read_text() != path.read_text()
