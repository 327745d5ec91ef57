"""The sweep runner: keys, caching, resume after failure, corrupt files, parallel = sequential.

Job functions count their calls by writing one file per call (workers are separate processes).
"""

import dataclasses
import hashlib
import json
import os
import uuid
from pathlib import Path

import numpy as np
import pytest

from latentpi_lite import config

from latentpi_lite.runner import sweep
from latentpi_lite.runner.backends import cluster_backend
from latentpi_lite.runner.jobs import RESULT_SCHEMA_VERSION, job_fields, job_key
from latentpi_lite.runner import jobs as sweep_jobs
from latentpi_lite.runner.jobs import Job


def counting_job(job):
    """Record the call, fail when told to by a marker file, return seeded and profile-dependent values."""
    calls_dir = Path(job.param("calls_dir"))
    (calls_dir / f"{job.seed}-{uuid.uuid4().hex}.call").touch()
    if (calls_dir / f"fail-{job.seed}").exists():
        raise ValueError(f"told to fail on seed {job.seed}")
    return {
        "seed_squared": job.seed ** 2,
        "draw": np.random.rand(),                       # global numpy RNG, seeded by the runner
        "outcomes": np.arange(job.seed + 1) % 2 == 0,   # numpy arrays are converted
    }


def not_a_dict_job(job):
    return [job.seed]


def unserialisable_job(job):
    return {"model": object()}


def calls(calls_dir, seed=None):
    pattern = "*.call" if seed is None else f"{seed}-*.call"
    return len(list(Path(calls_dir).glob(pattern)))


def make_jobs(calls_dir, seeds=(0, 1, 2, 3), experiment="unit_sweep", **overrides):
    fields = dict(experiment=experiment, task="toy", method="latent_pi", n_skills=20, data_fraction=1.0,
                  profile="quick", params={"calls_dir": str(calls_dir)})
    fields.update(overrides)
    return [Job(seed=seed, **fields) for seed in seeds]


@pytest.fixture
def dirs(tmp_path):
    calls_dir, results_dir = tmp_path / "calls", tmp_path / "results"
    calls_dir.mkdir()
    return calls_dir, results_dir


# --------------------------------------------------------------------------- keys


def test_key_is_sha256_of_canonical_json():
    job = Job("table_1a", "fetchpush", "latent_pi", 20, 0.5, 3, profile="full", params={"noise": (0.0, 0.1)},
              inputs={"demos": "ab" * 32}, code_version=2)
    canonical = json.dumps(
        {"job_type": "Job", "schema_version": RESULT_SCHEMA_VERSION,
         "fields": {"experiment": "table_1a", "task": "fetchpush", "method": "latent_pi", "n_skills": 20,
                    "data_fraction": 0.5, "seed": 3, "profile": "full", "params": [["noise", [0.0, 0.1]]],
                    "inputs": [["demos", "ab" * 32]], "code_version": 2}},
        sort_keys=True, separators=(",", ":"))
    assert job_key(job) == hashlib.sha256(canonical.encode()).hexdigest()


def test_key_changes_with_every_field_and_nothing_else(monkeypatch):
    base = Job("table_1a", "fetchpush", "latent_pi", 20, 1.0, 3, profile="quick",
               params={"episodes": 100, "noise": (0.0, 0.1)})
    same = Job("table_1a", "fetchpush", "latent_pi", np.int64(20), 1, np.int64(3), profile="quick",
               params=[("noise", [0.0, 0.1]), ("episodes", 100)])     # other spellings, same settings
    assert same == base and job_key(same) == job_key(base)
    changes = dict(experiment="table_1b", task="letters", method="latent_p", n_skills=None,
                   data_fraction=0.25, seed=4, profile="full", params={"episodes": 101, "noise": (0.0, 0.1)},
                   inputs={"letters_data": "0" * 64}, code_version=1)
    keys = {job_key(base)}
    for name, value in changes.items():
        keys.add(job_key(dataclasses.replace(base, **{name: value})))
    assert len(keys) == 1 + len(changes)

    @dataclasses.dataclass(frozen=True)
    class OtherJob(Job):                      # same fields, another type: another key
        pass
    other = OtherJob(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)})
    assert job_key(other) != job_key(base)
    monkeypatch.setattr(sweep_jobs, "RESULT_SCHEMA_VERSION", sweep_jobs.RESULT_SCHEMA_VERSION + 1)
    assert job_key(base) not in keys


@pytest.mark.parametrize("overrides, match", [
    (dict(experiment="a/b"), "experiment"), (dict(method=""), "method"),
    (dict(n_skills=0), "n_skills"), (dict(n_skills=2.5), "n_skills"),
    (dict(data_fraction=0.0), "data_fraction"), (dict(data_fraction=1.5), "data_fraction"),
    (dict(seed=-1), "seed"), (dict(seed=1.0), "seed"), (dict(profile="fast"), "profile"),
    (dict(params={"x": [1, {"a": 2}]}), r"params\['x'\]"), (dict(params={"x": float("nan")}), "finite"),
    (dict(params=[("x", 1), ("x", 2)]), "twice"), (dict(params=[("x",)]), "name, value"),
    (dict(inputs={"data": "not a hash"}), r"inputs\['data'\].*sha256"), (dict(inputs={"data": 3}), "sha256"),
    (dict(code_version=-1), "code_version"), (dict(code_version="1"), "code_version"),
])
def test_job_validates_fields(overrides, match):
    fields = dict(experiment="e", task="t", method="m", n_skills=5, data_fraction=0.5, seed=0, profile="quick")
    fields.update(overrides)
    with pytest.raises(ValueError, match=match):
        Job(**fields)


def test_job_params_and_round_trip_through_a_record():
    job = Job("e", "t", "m", None, 0.75, 2, "quick", params={"b": 1, "a": [1, 2]})
    assert job.params == (("a", (1, 2)), ("b", 1))
    assert job.param("a") == (1, 2) and job.param("zzz", default=None) is None
    assert job.profile == "quick"
    with pytest.raises(KeyError, match="zzz"):
        job.param("zzz")
    fields = json.loads(json.dumps(job_fields(job)))
    assert Job.from_fields(fields) == job
    with_inputs = Job("e", "t", "m", None, 0.75, 2, "quick", inputs={"b": None, "a": "f" * 64}, code_version=3)
    assert with_inputs.inputs == (("a", "f" * 64), ("b", None)) and with_inputs.input_hash("a") == "f" * 64
    assert Job.from_fields(json.loads(json.dumps(job_fields(with_inputs)))) == with_inputs
    with pytest.raises(KeyError, match="zzz"):
        with_inputs.input_hash("zzz")


# --------------------------------------------------------------------------- running and caching


def test_results_are_cached_and_a_second_run_calls_nothing(dirs):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir)
    first = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert calls(calls_dir) == 4 and (first.n_computed, first.n_cached) == (4, 0)
    for job, record in zip(jobs, first):
        path = results_dir / "unit_sweep" / f"{job_key(job)}.json"
        assert path.is_file() and json.loads(path.read_text()) == record
        assert record["key"] == job_key(job) and record["schema_version"] == RESULT_SCHEMA_VERSION
        assert record["job"] == job_fields(job) and record["job_type"] == "Job"
        assert record["result"]["seed_squared"] == job.seed ** 2
        assert record["result"]["outcomes"] == [i % 2 == 0 for i in range(job.seed + 1)]
        assert record["wall_time_s"] >= 0 and record["started_utc"] <= record["finished_utc"]
        assert record["provenance"]["profile"] == "quick"
    second = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert calls(calls_dir) == 4 and (second.n_computed, second.n_cached) == (0, 4)
    assert list(second) == list(first)
    assert "0 computed, 4 cached" in second.summary()


def test_duplicates_run_once_and_order_follows_the_input(dirs):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir, seeds=(3, 1, 3, 0, 1))
    records = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert calls(calls_dir) == 3
    assert [record["job"]["seed"] for record in records] == [3, 1, 3, 0, 1]
    assert records[0] == records[2]


def test_job_runs_under_its_seed_and_its_record_names_its_profile(dirs):
    calls_dir, results_dir = dirs
    before = dict(os.environ)
    quick, full = sweep.run_jobs(make_jobs(calls_dir, seeds=(5,)) + make_jobs(calls_dir, seeds=(5,), profile="full"),
                                 counting_job, results_dir=results_dir, progress=False)
    assert quick["provenance"]["profile"] == "quick" and full["provenance"]["profile"] == "full"
    assert dict(os.environ) == before                     # a job changes nothing around it
    np.random.seed(5)
    assert quick["result"]["draw"] == full["result"]["draw"] == np.random.rand()


def test_failed_job_is_named_others_stay_cached_and_rerun_computes_only_it(dirs):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir)
    (calls_dir / "fail-2").touch()
    with pytest.raises(sweep.JobFailedError, match=r"1 of 4 jobs failed") as caught:
        sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    message = str(caught.value)
    assert "seed=2" in message and "told to fail on seed 2" in message
    assert "seed=0" not in message and "seed=3" not in message       # jobs after the failure ran too
    assert isinstance(caught.value.__cause__, ValueError)
    cached = {path.stem for path in (results_dir / "unit_sweep").glob("*.json")}
    assert cached == {job_key(job) for job in jobs if job.seed != 2}
    (calls_dir / "fail-2").unlink()
    before = calls(calls_dir)
    records = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert calls(calls_dir) - before == 1 and calls(calls_dir, seed=2) == 2
    assert (records.n_computed, records.n_cached) == (1, 3)
    assert [record["result"]["seed_squared"] for record in records] == [0, 1, 4, 9]


def test_bad_results_fail_with_the_job_named(dirs):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir, seeds=(7,))
    with pytest.raises(sweep.JobFailedError, match=r"seed=7(.|\n)*must return a dict"):
        sweep.run_jobs(jobs, not_a_dict_job, results_dir=results_dir, progress=False)
    with pytest.raises(sweep.JobFailedError, match="object is not JSON-serialisable"):
        sweep.run_jobs(jobs, unserialisable_job, results_dir=results_dir, progress=False)
    assert not (results_dir / "unit_sweep").exists() or not list((results_dir / "unit_sweep").glob("*.json"))


def test_corrupt_partial_or_stale_files_are_recomputed(dirs):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir)
    first = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    paths = [results_dir / "unit_sweep" / f"{job_key(job)}.json" for job in jobs]
    text = paths[0].read_text()
    paths[0].write_text(text[: len(text) // 2])                          # partial write
    record = json.loads(paths[1].read_text())
    record["schema_version"] = 0                                         # stale schema
    paths[1].write_text(json.dumps(record))
    record = json.loads(paths[2].read_text())
    record["job"]["seed"] = 99                                           # fields do not match the job
    paths[2].write_text(json.dumps(record))
    paths[3].write_text("[]")                                            # not a record
    again = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert calls(calls_dir) == 8 and again.n_computed == 4
    assert [r["result"] for r in again] == [r["result"] for r in first]
    assert all(json.loads(path.read_text())["key"] == path.stem for path in paths)


def test_loky_with_two_workers_gives_the_sequential_results_in_input_order(dirs, tmp_path):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir, seeds=(4, 0, 3, 1, 2, 5))
    parallel = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, n_jobs=2, backend="loky", progress=True)
    sequential = sweep.run_jobs(jobs, counting_job, results_dir=tmp_path / "sequential", n_jobs=1, progress=False)
    assert calls(calls_dir) == 12
    assert [r["job"]["seed"] for r in parallel] == [4, 0, 3, 1, 2, 5]
    assert [r["result"] for r in parallel] == [r["result"] for r in sequential]
    assert [r["key"] for r in parallel] == [r["key"] for r in sequential]
    assert len({r["result"]["draw"] for r in parallel}) == len(jobs)    # seeded per job, not per worker


def test_run_jobs_validates_its_input(dirs):
    calls_dir, results_dir = dirs

    @dataclasses.dataclass
    class MutableJob:
        experiment: str = "e"

    with pytest.raises(ValueError, match="frozen"):
        sweep.run_jobs([MutableJob()], counting_job, results_dir=results_dir, progress=False)
    with pytest.raises(ValueError, match="frozen dataclass instance"):
        sweep.run_jobs([{"experiment": "e"}], counting_job, results_dir=results_dir, progress=False)
    with pytest.raises(ValueError, match="n_jobs"):
        sweep.run_jobs(make_jobs(calls_dir), counting_job, results_dir=results_dir, n_jobs=0)
    with pytest.raises(ValueError, match="callable"):
        sweep.run_jobs(make_jobs(calls_dir), "counting_job", results_dir=results_dir)
    assert calls(calls_dir) == 0


@dataclasses.dataclass(frozen=True)
class LetterJob:
    """A task's own job type: only ``experiment`` is required by the runner."""

    experiment: str
    letter: str
    seed: int
    calls_dir: str

    def param(self, name):
        return getattr(self, name)


def test_a_task_specific_job_type_works_and_load_results_reads_an_experiment(dirs):
    calls_dir, results_dir = dirs
    jobs = [LetterJob("fig2", letter, seed, str(calls_dir)) for letter, seed in (("m", 1), ("a", 0))]
    records = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert [r["job"]["letter"] for r in records] == ["m", "a"] and records[0]["job_type"] == "LetterJob"
    sweep.run_jobs(make_jobs(calls_dir, seeds=(0,)), counting_job, results_dir=results_dir, progress=False)
    loaded = sweep.load_results(results_dir, "fig2")
    assert [r["job"]["letter"] for r in loaded] == ["a", "m"]          # sorted by fields, not by file
    assert {r["key"] for r in loaded} == {r["key"] for r in records}
    # An old-schema record is skipped; an unreadable file is an error unless strict=False.
    stale = json.loads((results_dir / "fig2" / f"{records[0]['key']}.json").read_text())
    stale["schema_version"] = 0
    (results_dir / "fig2" / f"{'0' * 64}.json").write_text(json.dumps(stale))
    assert len(sweep.load_results(results_dir, "fig2")) == 2
    (results_dir / "fig2" / f"{'1' * 64}.json").write_text("{not json")
    with pytest.raises(ValueError, match="1 unreadable result file"):
        sweep.load_results(results_dir, "fig2")
    assert len(sweep.load_results(results_dir, "fig2", strict=False)) == 2
    with pytest.raises(ValueError, match="no results for experiment 'table_9'"):
        sweep.load_results(results_dir, "table_9")


def test_threading_backend_runs_jobs_of_any_profile(dirs):
    """The profile travels with the job (nothing is switched in the process), so threads can run
    jobs of several profiles at once."""
    calls_dir, results_dir = dirs
    records = sweep.run_jobs(make_jobs(calls_dir) + make_jobs(calls_dir, profile="full"), counting_job,
                             results_dir=results_dir, n_jobs=2, backend="threading", progress=False)
    assert [r["result"]["seed_squared"] for r in records] == [0, 1, 4, 9] * 2 and calls(calls_dir) == 8
    assert [r["provenance"]["profile"] for r in records] == ["quick"] * 4 + ["full"] * 4


def tiny_training_job(job):
    """A few seeded Adam steps of a small torch regression: float results that a worker could perturb."""
    import torch

    generator = torch.Generator().manual_seed(job.seed)
    inputs = torch.randn(64, 5, generator=generator)
    targets = inputs @ torch.randn(5, 2, generator=generator)
    layer = torch.nn.Linear(5, 2)
    optimiser = torch.optim.Adam(layer.parameters(), lr=1e-2)
    for _ in range(20):
        optimiser.zero_grad()
        loss = ((layer(inputs) - targets) ** 2).mean()
        loss.backward()
        optimiser.step()
    return {"loss": float(loss), "weight": layer.weight.detach().numpy(), "draw": np.random.rand()}


def test_dask_local_cluster_gives_the_loky_results_bit_for_bit(dirs, tmp_path):
    pytest.importorskip("dask.distributed", reason="the dask extra is in environment.txt; CI has it")
    calls_dir, _ = dirs
    jobs = make_jobs(calls_dir, seeds=(3, 1, 2), experiment="dask_sweep")
    on_loky = sweep.run_jobs(jobs, tiny_training_job, results_dir=tmp_path / "loky", n_jobs=2, backend="loky",
                             progress=False)
    on_dask = sweep.run_jobs(jobs, tiny_training_job, results_dir=tmp_path / "dask", n_jobs=2, backend="dask",
                             progress=False)
    assert on_dask.n_computed == 3
    assert [r["key"] for r in on_dask] == [r["key"] for r in on_loky]
    assert [r["result"] for r in on_dask] == [r["result"] for r in on_loky]   # exact float equality


def test_cluster_backend_rejects_an_address_for_local_backends():
    with pytest.raises(ValueError, match="scheduler_address"):
        with cluster_backend("loky", 2, scheduler_address="tcp://nowhere:8786"):
            pass


def test_run_jobs_defaults_to_one_local_job_and_logs_each_call(dirs, monkeypatch):
    calls_dir, results_dir = dirs
    seen = []
    real_backend = cluster_backend

    def spy(backend, n_jobs, scheduler_address=None):
        seen.append((backend, n_jobs, scheduler_address))
        return real_backend(backend, n_jobs, scheduler_address)

    monkeypatch.setattr(sweep, "cluster_backend", spy)
    jobs = make_jobs(calls_dir, seeds=(0, 1))
    log: list = []
    sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False, n_jobs=2, backend="threading", log=log)
    sweep.run_jobs(make_jobs(calls_dir, seeds=(0, 1, 2)), counting_job, results_dir=results_dir, progress=False,
                   log=log)
    sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False, log=log)
    assert seen == [("threading", 2, None), ("loky", 1, None)]         # the last call ran nothing
    assert [(r.n_computed, r.n_cached) for r in log] == [(2, 0), (1, 2), (0, 2)]
    sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert len(log) == 3, "a call without the log is not logged"
    with pytest.raises(ValueError, match="log must be a list"):
        sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False, log=())
    with pytest.raises(ValueError, match="results_dir must be a folder path"):
        sweep.run_jobs(jobs, counting_job, results_dir=None, progress=False)


def test_cached_records_reads_exactly_the_jobs_asked_for_and_computes_nothing(dirs):
    calls_dir, results_dir = dirs
    jobs = make_jobs(calls_dir, seeds=(2, 0, 1))
    computed = sweep.run_jobs(jobs, counting_job, results_dir=results_dir, progress=False)
    assert calls(calls_dir) == 3
    read = sweep.cached_records(jobs, results_dir)
    assert read == list(computed) and [r["job"]["seed"] for r in read] == [2, 0, 1]
    with pytest.raises(sweep.MissingResultsError, match=r"1 of 4 jobs have no valid cached record"):
        sweep.cached_records(make_jobs(calls_dir, seeds=(2, 0, 1, 7)), results_dir)
    assert calls(calls_dir) == 3                                        # nothing was computed
