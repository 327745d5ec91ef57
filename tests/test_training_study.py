"""The FetchPush training study (latentpi_lite.experiments.fetchpush.study and its report)."""

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.experiments.fetchpush import study as ts
from latentpi_lite.experiments.fetchpush import study_settings as tss
from latentpi_lite.experiments.fetchpush import study_report as tr
from latentpi_lite.experiments.profiles import replace_fields
from latentpi_lite.runner.jobs import Job, job_fields, job_key
from tests.fetchpush_tiny import TINY

#: The study on tiny FetchPush settings: every part, rule and output, in seconds.
#: A results folder without demonstrations: the jobs listed there are never run.
NO_FILES_DIR = Path(__file__).parent / "no_such_results_folder"
STUDY = tss.StudySettings(recipe=replace_fields(TINY, tss.RECIPE_CHANGES), checkpoints=(1, 2),
                          weight_checkpoints=(1, 2), size_checkpoints=(1, 2), n_seeds=2, size_seeds=1,
                          n_validation_rollouts=2, size_pool=4, n_demos_candidates=(2, 4),
                          action_weights=(1.0, 10.0), cause_action_weights=(1.0,), variant_updates=2,
                          profile="quick")


def fake_records(jobs, success_of):
    """Records as the sweep writes them, ``success_of(job) -> [test success per checkpoint]``."""
    records = []
    for job in jobs:
        checkpoints = list(dict(job.params)["study.checkpoints"])
        success = success_of(job)
        records.append({"key": job_key(job), "job": job_fields(job), "result": {
            "part": dict(job.params)["study.part"], "checkpoints": checkpoints, "test_success_percent": success,
            "validation_rollout_success_percent": success, "validation_action_mse": [0.1] * len(checkpoints),
            "kept_test_success_percent": success[-1], "encoder_gradient_norms": {},
            "ema_test_success_percent": [value + 1 for value in success],
            "ema_validation_rollout_success_percent": list(success)}})
    return records


def test_settings_are_checked_and_the_sizes_cover_every_candidate_row():
    assert STUDY.sizes() == (1, 2, 3, 4)                     # 25..100 % of 2 and of 4
    full = tss.study_settings("full")
    assert full.sizes() == (400, 800, 1200, 1600, 2400, 3200)
    assert full.recipe.train.learning_rate == 1e-3 and full.recipe.model.normalizer_std_floor == 0.00316
    assert tss.study_settings("quick").profile == "quick"
    assert tss.study_settings("paper") == full                        # one study sizes both long profiles
    assert tss.study_settings("quick").recipe.evaluation.n_test_episodes == 2   # the pins are not quick's
    assert full.checkpoints_of("variant", "batch64_bf16") == (250, 500, 1000, 1500, 2000, 3000)
    assert full.checkpoints[-1] >= 12000 and len(full.checkpoints) >= 5         # the minimum
    assert full.checkpoints_of("variant", "cosine") == (12000,)
    for bad in ({"checkpoints": (2, 1)}, {"checkpoints": ()}, {"n_seeds": 0}, {"action_weights": (0.0,)},
                {"n_demos_candidates": (6400,)}, {"size_seeds": 0}, {"profile": "huge"},
                {"recipe": replace_fields(TINY, tss.CAUSE_CHANGES)}):   # the cause arm would repeat it
        with pytest.raises(ValueError):
            replace_fields(STUDY, bad)
    with pytest.raises(ValueError, match="variant"):
        STUDY.part_recipe("curve", 4, 1.0, variant="cosine")


def test_the_size_rule_picks_the_n_whose_bc_row_is_closest_to_the_paper():
    # BC's plateau rises with the data: 55, 70, 78, 84 % at 1, 2, 3, 4 demonstrations. N = 4's row
    # (1, 2, 3, 4 demos) is near the paper's (59, 74, 79, 83); N = 2's (1, 1, 2, 2) is not.
    plateau = {1: 55.0, 2: 70.0, 3: 78.0, 4: 84.0}
    records = fake_records(ts.size_jobs(STUDY, NO_FILES_DIR), lambda job: [plateau[round(job.data_fraction * 4)]] * 2)
    n, distances = ts.choose_n_demos(STUDY, records, NO_FILES_DIR)
    assert n == 4 and distances[4] < distances[2]
    assert distances[4] == pytest.approx(np.sqrt(np.mean((np.array([55, 70, 78, 84]) - np.array(ts.paper_bc_row())) ** 2)))
    # Equal distances: the smaller N.
    flat = fake_records(ts.size_jobs(STUDY, NO_FILES_DIR), lambda job: [50.0, 50.0])
    assert ts.choose_n_demos(STUDY, flat, NO_FILES_DIR)[0] == 2
    with pytest.raises(ValueError, match="no result"):
        ts.choose_n_demos(STUDY, records[1:], NO_FILES_DIR)


def test_the_weight_rule_uses_validation_success_and_ignores_the_cause_arm():
    jobs = ts.weight_jobs(STUDY, 4, NO_FILES_DIR)
    assert {dict(job.params)["model.normalizer_std_floor"] for job in jobs} == {0.0, 0.00316}

    def success(job):
        params = dict(job.params)
        if params["model.normalizer_std_floor"] == 0.0:
            return [100.0, 100.0]                             # the cause arm would win: it must not choose
        return [0.0, 60.0] if params["model.action_weight"] == 10.0 else [0.0, 40.0]

    weight, scores = ts.choose_action_weight(STUDY, fake_records(jobs, success), 4, NO_FILES_DIR)
    assert weight == 10.0 and scores == {1.0: 40.0, 10.0: 60.0}
    tie, _ = ts.choose_action_weight(STUDY, fake_records(jobs, lambda job: [5.0, 5.0]), 4, NO_FILES_DIR)
    assert tie == 1.0                                           # ties: the smaller lambda


def test_selection_rules_and_plateau_budgets_from_curves():
    jobs = ts.curve_jobs(STUDY, 4, 10.0, NO_FILES_DIR)
    records = fake_records(jobs, lambda job: [40.0 + job.seed, 80.0 + job.seed])
    for record in records:                                     # validation prefers the first checkpoint
        record["result"]["validation_rollout_success_percent"] = [90.0, 10.0]
        record["result"]["kept_test_success_percent"] = 60.0
    rules = tr.selection_rules(records)
    assert rules["bc"] == {"final": 80.5, "kept": 60.0, "validation_rollouts": 40.5, "best_test": 81.5,
                           "average_validation_rollouts": 81.5, "final_average": 81.5}
    budgets = tr.plateau_budgets(records, tolerance=3.0)                       # of the average's curve
    assert budgets["latent_pi"]["updates"] == 2 and budgets["latent_pi"]["plateau"] == 81.5
    assert tr.plateau_budgets(records, tolerance=3.0, average=False)["latent_pi"]["plateau"] == 80.5
    assert tr.plateau_budgets(records, tolerance=40.0)["bc"]["updates"] == 1      # 41.5 is within 40 of 81.5


def test_a_result_that_disagrees_with_its_job_is_rejected():
    job = ts.curve_jobs(STUDY, 4, 10.0, NO_FILES_DIR)[0]
    good = {"part": "curve", "checkpoints": [1, 2], "test_success_percent": [0.0, 50.0],
            "validation_rollout_success_percent": [0.0, 50.0], "validation_action_mse": [0.2, 0.1],
            "ema_test_success_percent": [0.0, 40.0], "ema_validation_rollout_success_percent": [0.0, 40.0],
            "ema_validation_action_mse": [0.2, 0.1],
            "kept_update": 2, "kept_test_success_percent": 50.0, "kept_validation_rollout_success_percent": 50.0,
            "kept_validation_action_mse": 0.1, "encoder_gradient_norms": {}, "n_train_episodes": 4,
            "updates_per_epoch": 1, "n_epochs": 2, "train_wall_time_s": 1.0, "seconds_per_update": 0.5,
            "eval_wall_time_s": 1.0, "precision": "fp32", "device": "cpu"}
    fields = job_fields(job)
    assert ts.check_study_result(fields, good) == []
    assert ts.check_study_result(fields, good | {"checkpoints": [1, 3]})
    assert ts.check_study_result(fields, good | {"test_success_percent": [50.0]})
    assert ts.check_study_result(fields, good | {"part": "size"})
    assert ts.check_study_result(fields, good | {"test_success_percent": [0.0, 150.0]})
    assert ts.check_study_result(fields, good | {"ema_test_success_percent": []})   # the job keeps an average
    with pytest.raises(ValueError, match="training-study"):
        ts.split_job(Job(experiment="x", task="fetchpush", method="bc", n_skills=None, data_fraction=1.0,
                               seed=0, profile="quick", params=dict(job.params) | {"study.extra": 1}))


def test_the_stage_runs_every_part_writes_its_files_and_rereads_the_cache(tmp_path):
    ctx = RunContext("quick", tmp_path / "figures", tmp_path / "results", command="test")
    output = tr.convergence(ctx, study=STUDY, progress=False)
    assert sorted(path.name for path in output.files) == ["convergence.csv", "convergence.md", "convergence.png"]
    records = output.records[ts.EXPERIMENT]
    parts = [record["result"]["part"] for record in records]
    assert parts.count("size") == 4 and parts.count("weight") == 2 * 2 * 2 + 2 and parts.count("curve") == 8
    assert parts.count("variant") == len(tss.VARIANTS) * len(ts.VARIANT_METHODS) * 2
    latent = [r for r in records if r["job"]["method"] in ("latent_p", "latent_pi") and r["result"]["part"] == "weight"]
    assert all(set(r["result"]["encoder_gradient_norms"]) == {"initial", "final"} for r in latent)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "figures" / "convergence.csv").read_text())))
    assert len(rows) == sum(len(record["result"]["checkpoints"]) for record in records)
    assert set(rows[0]) == set(tr.CSV_COLUMNS) and all(row["ema_test_success_percent"] != "" for row in rows)
    assert {row["variant"] for row in rows if row["part"] == "variant"} == set(tss.VARIANTS)
    text = (tmp_path / "figures" / "convergence.md").read_text()
    assert "Chosen N =" in text and "Chosen lambda =" in text and (tmp_path / "figures" / "convergence.png.provenance.json").exists()
    first_csv = (tmp_path / "figures" / "convergence.csv").read_text()
    again = ts.run_study(STUDY, ctx, progress=False)               # everything from the cache, same numbers
    assert again.all_records() == records
    tr.convergence(ctx, study=STUDY, progress=False)
    assert (tmp_path / "figures" / "convergence.csv").read_text() == first_csv
    # calibrating (asked for explicitly) writes N, lambda and the budgets into a copy of the data
    import json
    import shutil

    from latentpi_lite.experiments.fetchpush import calibrated
    from latentpi_lite.experiments.fetchpush import settings as fs

    path = shutil.copy(calibrated.CALIBRATION_PATH, tmp_path / "calibration.json")
    before, package = path.read_text(), calibrated.CALIBRATION_PATH.read_text()
    with pytest.raises(ValueError, match="refusing to change"):
        tr.calibrate(ctx, path=path, study=STUDY, progress=False)
    assert path.read_text() == before
    tr.calibrate(ctx, path=path, allow_change=True, study=STUDY, progress=False)
    values = tr.calibrated_values(again)
    read = fs.sweep_settings("full", calibration_path=path)
    assert read.data.n_train_demos == again.n_demos and read.model.action_weight == again.action_weight
    assert read.method_updates == values["fetchpush.method_updates"]
    assert [name for name, _ in read.method_updates] == ["bc", "mdn", "latent_p", "latent_pi"]
    assert read.evaluation.noise_levels == fs.sweep_settings("full").evaluation.noise_levels    # not the study's
    entry = json.loads(path.read_text())["entries"]["fetchpush.method_updates"]
    assert entry["provenance"]["figure"] == "figures/convergence.md" and entry["provenance"]["profile"] == "quick"
    assert calibrated.CALIBRATION_PATH.read_text() == package
