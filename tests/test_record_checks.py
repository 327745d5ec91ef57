"""A cached record is checked for consistency, not only range: every number it derives from
others it holds is recomputed on read, and a record that disagrees with itself is not served.
A record whose result is malformed, out of range or not the job's is logged with its path and
recomputed, a computed result that fails its check fails the job, and the checker (``schema``)
itself tells bools, NaN and ragged lists from numbers.

The records are the committed ones (``results/full/``), copied into ``tmp_path`` before any
change; the Fig. 2 records (none committed) are a minimal well-formed result built here.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import re
from pathlib import Path

import pytest

from latentpi_lite.core import metrics, schema
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.fetchpush import table3 as t3
from latentpi_lite.experiments.letters import job as fig2_job
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.fetchpush import study as ts
from latentpi_lite.runner import sweep
from latentpi_lite.runner.jobs import Job, job_fields, job_key, result_path

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)
from sweep_stand_ins import fake_fetchpush_job
from sweep_stand_ins import workspace  # noqa: F401  (a fixture)

COMMITTED = Path(__file__).resolve().parents[1] / "results" / "full"
CHECKS = {"fetchpush": fj.check_fetchpush_result, "fetchpush_reference": t3.check_expert_result,
          "training_study": ts.check_study_result}


def _records(experiment: str) -> list[dict]:
    return [json.loads(path.read_text()) for path in sorted((COMMITTED / experiment).glob("*.json"))]


def _fetchpush_record(with_disturbances: bool) -> dict:
    """A committed FetchPush record: a Table III cell's (with the disturbance grid) or another."""
    return next(record for record in _records("fetchpush")
                if bool(record["result"].get("disturbance_success_percent")) == with_disturbances
                and len(record["result"]["noise_levels"]) == 5)


def _committed_result(job) -> dict:
    """The job function of a rerun: the committed record's result (what the job computes again)."""
    return json.loads((COMMITTED / job.experiment / f"{job_key(job)}.json").read_text())["result"]


def _problems(experiment: str, record: dict) -> list[str]:
    return CHECKS[experiment](record["job"], record["result"])


def _assert_not_served(tmp_path: Path, experiment: str, record: dict, match: str) -> None:
    """``record`` fails its check with a problem matching ``match``; written into a results folder in
    ``tmp_path`` it is neither served by ``cached_records`` nor by ``run_jobs``, which computes the
    job again; the unaltered record, in its place, is served."""
    problems = _problems(experiment, record)
    assert any(match in problem for problem in problems), (match, problems)
    job = Job.from_fields(record["job"])
    assert job_key(job) == record["key"]
    root = tmp_path / "results"
    path = result_path(job, root)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))
    with pytest.raises(sweep.MissingResultsError):
        sweep.cached_records([job], root, check_result=CHECKS[experiment])
    again = sweep.run_jobs([job], _committed_result, results_dir=root, n_jobs=1, progress=False,
                           check_result=CHECKS[experiment])
    assert (again.n_computed, again.n_cached) == (1, 0)
    assert again[0]["result"] == _committed_result(job)
    served = sweep.cached_records([job], root, check_result=CHECKS[experiment])
    assert served[0]["result"] == _committed_result(job)


# ------------------------------------------------------------------ every committed record passes


@pytest.mark.parametrize("experiment", sorted(CHECKS))
def test_every_committed_record_passes_its_check(experiment):
    records = _records(experiment)
    assert records, experiment
    failing = {record["key"]: _problems(experiment, record) for record in records if _problems(experiment, record)}
    assert failing == {}


def test_the_committed_aucs_are_the_area_under_their_own_rates():
    for record in _records("fetchpush"):
        result = record["result"]
        recomputed = metrics.robustness_auc(result["noise_levels"], result["success_percent_per_level"])
        assert math.isclose(result["robustness_auc"], recomputed, rel_tol=1e-9), record["key"]


# ------------------------------------------------------------------ FetchPush records


def test_an_in_range_but_wrong_auc_is_not_served(tmp_path):
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    assert _problems("fetchpush", record) == []
    record["result"]["robustness_auc"] += 0.01          # still in [0, 100]
    assert 0 <= record["result"]["robustness_auc"] <= 100
    _assert_not_served(tmp_path, "fetchpush", record, "robustness_auc")


def test_an_auc_off_by_rounding_only_is_accepted():
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    record["result"]["robustness_auc"] *= 1 + 1e-12
    assert _problems("fetchpush", record) == []


def test_a_per_level_rate_that_is_no_whole_number_of_episodes_is_not_served(tmp_path):
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    result = record["result"]
    result["success_percent_per_level"][2] += 0.5
    result["robustness_auc"] = metrics.robustness_auc(result["noise_levels"], result["success_percent_per_level"])
    _assert_not_served(tmp_path, "fetchpush", record, "success_percent_per_level[2]")


def test_a_per_level_rate_changed_alone_breaks_the_auc():
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    rates = record["result"]["success_percent_per_level"]
    level = next(index for index in range(1, len(rates)) if rates[index] >= 1.0)
    rates[level] -= 1.0                                            # a whole episode: only the AUC disagrees
    problems = _problems("fetchpush", record)
    assert problems and all("robustness_auc" in problem for problem in problems), problems


def test_a_table_3_rate_that_is_no_whole_number_of_episodes_is_not_served(tmp_path):
    record = copy.deepcopy(_fetchpush_record(with_disturbances=True))
    assert _problems("fetchpush", record) == []
    kind = next(iter(record["result"]["disturbance_success_percent"]))
    rates = record["result"]["disturbance_success_percent"][kind]
    rates[1] = rates[1] + 0.5 if rates[1] < 100 else rates[1] - 0.5
    _assert_not_served(tmp_path, "fetchpush", record, f"disturbance_success_percent.{kind}[1]")


def test_a_clean_success_that_is_not_its_episodes_rate_is_not_served(tmp_path):
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    result = record["result"]
    result["success_percent"] += -1.0 if result["success_percent"] >= 1.0 else 1.0
    result["success_percent_per_level"][0] = result["success_percent"]
    result["robustness_auc"] = metrics.robustness_auc(result["noise_levels"], result["success_percent_per_level"])
    _assert_not_served(tmp_path, "fetchpush", record, "not the clean episodes' rate")


def test_a_training_set_size_that_is_not_the_jobs_is_not_served(tmp_path):
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    record["result"]["n_train_episodes"] += 1
    _assert_not_served(tmp_path, "fetchpush", record, "n_train_episodes")


def test_a_kept_epoch_past_the_last_epoch_is_not_served(tmp_path):
    record = copy.deepcopy(_fetchpush_record(with_disturbances=False))
    record["result"]["best_epoch"] = record["result"]["n_epochs"]
    _assert_not_served(tmp_path, "fetchpush", record, "best_epoch")


# ------------------------------------------------------------------ training-study records


def _study_record() -> dict:
    return copy.deepcopy(next(record for record in _records("training_study") if record["result"]["updates_per_epoch"] > 1))


@pytest.mark.parametrize("name, change, match", [
    ("seconds_per_update", lambda r: r["seconds_per_update"] * (1 + 1e-6), "seconds_per_update"),
    ("n_train_episodes", lambda r: r["n_train_episodes"] + 1, "n_train_episodes"),
    ("updates_per_epoch", lambda r: r["updates_per_epoch"] + 1, "updates_per_epoch"),
    ("kept_update", lambda r: r["kept_update"] + 1, "kept_update"),
    ("kept_update", lambda r: (r["n_epochs"] + 1) * r["updates_per_epoch"], "kept_update"),
])
def test_a_study_record_whose_derived_numbers_disagree_is_not_served(tmp_path, name, change, match):
    record = _study_record()
    assert _problems("training_study", record) == []
    record["result"][name] = change(record["result"])
    _assert_not_served(tmp_path, "training_study", record, match)


# ------------------------------------------------------------------ Fig. 2 records


def _letter_job_and_result() -> tuple[dict, dict]:
    """The fields of a one-letter Fig. 2 job and a well-formed result of it whose derived entries agree."""
    settings = letters_settings.fig2_settings("quick", {"letters": ("a",), "observation_levels": (0.01,),
                                                "plant_levels": (0.02,), "observation_stress_level": 1.0,
                                                "plant_stress_level": 2.0})
    job = Job(experiment="fig2_letters", task="letters", method="latent_pi", n_skills=10, data_fraction=1.0,
                    seed=0, profile="quick", params=settings.job_params(), inputs={"letters_data": "0" * 64})
    n_steps, kinds, spaces = 4, letters_settings.NOISE_KINDS, fig2_job.SPACES
    per_kind = lambda make: {kind: make(kind) for kind in kinds}  # noqa: E731
    entry = {"n_steps": n_steps, "n_data_sequences": 10,
             "levels": {kind: list(settings.levels(kind)) for kind in kinds},
             "curves": {space: per_kind(lambda kind: [[1.0] * n_steps, [2.0] * n_steps]) for space in spaces},
             "bias": {space: per_kind(lambda kind: [[0.5] * n_steps, [0.7] * n_steps]) for space in spaces},
             "examples": per_kind(lambda kind: [[[[0.0, 0.0, 0.0]] * n_steps] * 2, [[[0.1, 0.0, 0.0]] * n_steps] * 2]),
             "spread": per_kind(lambda kind: [0.0, 0.3]),
             "stress": {space: per_kind(lambda kind: 3.0) for space in spaces},
             "stress_levels": {kind: settings.stress_level(kind) for kind in kinds},
             "data_spread": 1.0, "skills_used_zero_noise": [0, 2]}
    train_loss = [9.87654321, 5.5, 3.123456789]
    result = {"letters": {"a": entry},
              "training": {"n_epochs": 3, "best_epoch": 2, "first_train_loss": train_loss[0],
                           "last_train_loss": train_loss[-1], "best_val_loss": 3.5,
                           "teacher_forced_action_mse": 0.1, "action_variance": 0.2, "n_train": 9, "n_val": 1,
                           "model_config": {}, "train_config": {}, "val_terms": {"elbo": [1.0, 2.0, 3.0]},
                           "train_loss": fig2_job._rounded(train_loss), "learning_rates": [1e-3] * 3,
                           "val_indices": [4],
                           "selection": {"rule": "rollout", "candidates": [{"n_misread": 0, "mean_shape_error": 1.0}]}},
              "window_ablation": {}, "data": {"source": "test", "sha256": "0" * 64, "n_sequences": 10},
              "timings": {"train_s": 1.25, "rollouts_and_metrics_s": 0.5, "total_s": 1.75}, "device": "cpu"}
    return json.loads(json.dumps(job_fields(job))), json.loads(json.dumps(result))


def _set(path: str, value):
    def change(result):
        *parents, last = path.split(".")
        node = result
        for name in parents:
            node = node[int(name)] if isinstance(node, list) else node[name]
        node[int(last) if isinstance(node, list) else last] = value(node[int(last) if isinstance(node, list) else last])
    return change


@pytest.mark.parametrize("change, match", [
    (_set("letters.a.curves.latent.plant.0", lambda row: [1.5] + row[1:]), "curves.latent: the zero-noise row"),
    (_set("letters.a.bias.position.observation.0", lambda row: [0.6] + row[1:]), "bias.position: the zero-noise row"),
    (_set("letters.a.examples.plant.0.0.0", lambda point: [0.01, 0.0, 0.0]), "examples: the zero-noise row"),
    (_set("letters.a.spread.observation.0", lambda value: 0.001), "spread: the zero-noise row"),
    (_set("letters.a.stress_levels.plant", lambda value: value + 0.5), "stress_levels.plant"),
    (_set("training.first_train_loss", lambda value: value + 1e-3), "first_train_loss"),
    (_set("training.last_train_loss", lambda value: value - 1e-3), "last_train_loss"),
    (_set("training.best_epoch", lambda value: 3), "best_epoch"),
    (_set("training.n_epochs", lambda value: 4), "one value per epoch"),
    (_set("training.learning_rates", lambda value: value[:2]), "learning_rates"),
    (_set("training.val_indices", lambda value: [1, 4]), "val_indices"),
    (_set("training.n_val", lambda value: 2), "n_sequences"),
    (_set("timings.total_s", lambda value: value + 0.25), "total_s"),
])
def test_a_letter_record_that_disagrees_with_itself_is_refused(change, match):
    fields, result = _letter_job_and_result()
    assert fig2_job.check_letter_result(fields, result) == []
    change(result)
    problems = fig2_job.check_letter_result(fields, result)
    assert any(match in problem for problem in problems), (match, problems)


def test_a_letter_record_that_disagrees_with_itself_is_not_served(tmp_path):
    fields, result = _letter_job_and_result()
    job = Job.from_fields(fields)
    root = tmp_path / "results"
    good = sweep.run_jobs([job], _letter_stand_in, results_dir=root, n_jobs=1, progress=False,
                          check_result=fig2_job.check_letter_result)
    assert sweep.cached_records([job], root, check_result=fig2_job.check_letter_result)[0]["result"] == good[0]["result"]
    path = result_path(job, root)
    record = json.loads(path.read_text())
    record["result"]["training"]["first_train_loss"] += 1e-3
    path.write_text(json.dumps(record))
    with pytest.raises(sweep.MissingResultsError):
        sweep.cached_records([job], root, check_result=fig2_job.check_letter_result)
    again = sweep.run_jobs([job], _letter_stand_in, results_dir=root, n_jobs=1, progress=False,
                           check_result=fig2_job.check_letter_result)
    assert (again.n_computed, again.n_cached) == (1, 0) and again[0]["result"] == good[0]["result"]


def _letter_stand_in(job) -> dict:
    """The job function of the Fig. 2 stand-in: the well-formed result built above."""
    return _letter_job_and_result()[1]


# ------------------------------------------------------------------ results checked on read and after computing

@pytest.mark.parametrize("bad_result, problem", [
    ({"foo": 1}, "lacks"), ("a string", "not a JSON object"),
    ("nan", "is nan, expected a number"), (999.0, r"outside \[0, 100\]"), (True, "expected a number"),
])
def test_a_bad_cached_result_is_logged_with_its_path_and_recomputed(workspace, caplog, bad_result, problem):
    """A record with a valid wrapper and a bad result is named in the log and recomputed."""
    results, _ = workspace
    jobs = ef.table_jobs(TINY, results, ["table_1a"])[:2]
    first = sweep.run_jobs(jobs, fake_fetchpush_job, results, progress=False, check_result=fj.check_fetchpush_result)
    path = result_path(jobs[0], results)
    record = json.loads(path.read_text())
    if isinstance(bad_result, dict) or bad_result == "a string":
        record["result"] = bad_result
    else:
        record["result"]["success_percent"] = float(bad_result) if bad_result == "nan" else bad_result
    path.write_text(json.dumps(record))
    with caplog.at_level(logging.WARNING, logger=sweep.__name__):
        again = sweep.run_jobs(jobs, fake_fetchpush_job, results, progress=False, check_result=fj.check_fetchpush_result)
    assert (again.n_computed, again.n_cached) == (1, 1)
    assert str(path) in caplog.text and caplog.text.count("ignoring result file") == 1
    assert any(re.search(problem, message) for message in caplog.messages), caplog.text
    assert again[0]["result"] == first[0]["result"]
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=f"unreadable result file.*{path.name}"):
        sweep.load_results(results, ef.EXPERIMENT, check_result=fj.check_fetchpush_result)


def test_results_that_disagree_with_their_job_are_refused():
    """Beyond types and ranges: the job's noise grid and episode count, internal agreement."""
    job = ef.make_job("bc", None, 1.0, 0, TINY, inputs={name: None for name in fj.INPUT_NAMES})
    fields, good = job_fields(job), fake_fetchpush_job(job)
    assert fj.check_fetchpush_result(fields, good) == []
    cases = {"noise_levels": [0.0, 0.5], "clean_success": [True], "success_percent": 0.0,
             "success_percent_per_level": [50.0]}
    for name, value in cases.items():
        assert fj.check_fetchpush_result(fields, {**good, name: value}), name


def test_a_computed_result_that_fails_its_check_fails_the_job_and_is_not_cached(workspace):
    """A job_fn returning an out-of-range result is a failed job, not a cached record."""
    results, _ = workspace
    jobs = ef.table_jobs(TINY, results, ["table_1a"])[:1]
    with pytest.raises(sweep.JobFailedError, match="fails its check.*outside"):
        sweep.run_jobs(jobs, out_of_range_job, results, progress=False, check_result=fj.check_fetchpush_result)
    assert not result_path(jobs[0], results).exists() and \
        not list(result_path(jobs[0], results).parent.glob("*.claim"))


def out_of_range_job(job):
    return {**fake_fetchpush_job(job), "success_percent": 499.5}


def letter_result(n_steps=4, letters_=("a",), sha="0" * 64, levels=(0.01,)):
    """A minimal well-formed Fig. 2 result (observation and plant levels both ``levels``)."""
    n_levels = 1 + len(levels)
    per_kind = lambda make: {kind: make() for kind in letters_settings.NOISE_KINDS}  # noqa: E731
    entry = {"n_steps": n_steps, "n_data_sequences": 5,
             "levels": per_kind(lambda: [0.0, *levels]),
             "curves": {space: per_kind(lambda: [[1.0] * n_steps] * n_levels) for space in fig2_job.SPACES},
             "examples": per_kind(lambda: [[[[0.0, 0.0, 0.0]] * n_steps] * 2] * n_levels),
             "spread": per_kind(lambda: [0.5] * n_levels),
             "stress": {space: per_kind(lambda: 2.0) for space in fig2_job.SPACES},
             "stress_levels": per_kind(lambda: 1.0), "data_spread": 1.0, "skills_used_zero_noise": [0, 2],
             "bias": {space: per_kind(lambda: [[0.5] * n_steps] * n_levels) for space in fig2_job.SPACES}}
    return {"letters": {letter: entry for letter in letters_},
            "training": {"n_epochs": 3, "best_epoch": 2, "first_train_loss": 9.0, "last_train_loss": 3.0,
                         "best_val_loss": 3.5, "teacher_forced_action_mse": 0.1, "action_variance": 0.2,
                         "n_train": 9, "n_val": 1, "model_config": {}, "train_config": {},
                         "val_terms": {"elbo": [1.0, 2.0]},
                         "selection": {"rule": "rollout", "candidates": [{"n_misread": 0, "mean_shape_error": 1.0}]}},
            "window_ablation": {},
            "data": {"source": "test", "sha256": sha, "n_sequences": 10},
            "timings": {"train_s": 1.0}, "device": "cpu"}


def test_letter_results_are_checked_against_their_job():
    """Fig. 2 records: letters, levels, data hash and array shapes must fit the job."""
    settings = letters_settings.fig2_settings("quick", {"letters": ("a",), "observation_levels": (0.01,), "plant_levels": (0.01,),
                                           "observation_stress_level": 1.0, "plant_stress_level": 1.0})
    job = Job(experiment=fig2_job.EXPERIMENT, task="letters", method="latent_pi", n_skills=10,
                    data_fraction=1.0, seed=0, profile="quick", params=settings.job_params(),
                    inputs={"letters_data": "0" * 64})
    fields = json.loads(json.dumps(job_fields(job)))
    good = letter_result()
    assert fig2_job.check_letter_result(fields, good) == []
    bad_curve = json.loads(json.dumps(good))
    bad_curve["letters"]["a"]["curves"]["latent"]["plant"][0] = [1.0]         # ragged
    bad_value = json.loads(json.dumps(good))
    bad_value["letters"]["a"]["curves"]["position"]["observation"][1][2] = "1.5"
    for bad, match in ((letter_result(letters_=("a", "m")), "letters"), (letter_result(sha="1" * 64), "sha256"),
                       (letter_result(levels=(0.02,)), "levels"), (bad_curve, "rectangular"),
                       (bad_value, "str where numbers belong"), ({**good, "letters": "a"}, "expected an object")):
        problems = fig2_job.check_letter_result(fields, bad)
        assert problems and any(match in problem for problem in problems), (match, problems)


def test_schema_specs():
    """The checker itself: bools are not numbers, NaN only where allowed, ragged lists caught."""
    assert schema.problems(True, schema.Number()) and schema.problems(1.5, schema.Number(integer=True))
    assert schema.problems(float("inf"), schema.Number()) and not schema.problems(None, schema.Number(none=True))
    assert not schema.problems([[1, 2.5], [None, 3]], schema.Array(2, none=True))
    assert schema.problems([[1, 2.5], [None, 3]], schema.Array(2))
    assert schema.problems([[1, 2], [3]], schema.Array(2)) and schema.problems([1, True], schema.Array(1))
    assert schema.problems([1, 2], schema.Array(1, shape=(3,)))
    assert schema.problems({"a": 1}, schema.MapOf(schema.Number(), keys=("a", "b")))
    assert schema.problems({"x": [1, "2"]}, {"x": schema.ListOf(schema.Number())}) == [
        "result.x[1] is str '2', expected a number"]
