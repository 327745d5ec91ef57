"""The code is part of every job's key: edited code recomputes its jobs, registered code keeps the cache.

The committed records in ``results/full/`` stay valid only while the code that computed them is
the registered one (``latentpi_lite/data/code_versions.json``); these tests fail when the code
changes without a registration, and show on a copy of the package that an edited trainer
constant recomputes its job while an edited comment or docstring does not.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from latentpi_lite.pipeline import reproduce
from latentpi_lite.runner import code_versions
from latentpi_lite.runner.jobs import job_key
from latentpi_lite.runner.jobs import Job

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "results" / "full"


def committed_records(experiment: str) -> list[dict]:
    return [json.loads(path.read_text()) for path in sorted((COMMITTED / experiment).glob("*.json"))]


def test_every_experiments_code_is_the_registered_one():
    """Fails after an edit of code that computes jobs: bump the experiment's CODE_VERSION if the edit
    changes results, then `python -m latentpi_lite code-versions --register`; register without a bump
    only after the committed tables re-render byte-identical (docs/decisions.md, 'Runner')."""
    lines = code_versions.status(reproduce.code_experiments())
    assert all("NOT registered" not in line for line in lines), "\n".join(lines)


def test_the_current_code_lists_the_committed_fetchpush_jobs_under_their_keys(monkeypatch):
    from latentpi_lite.experiments.fetchpush import job as fetchpush_job
    from latentpi_lite.experiments.fetchpush import calibration as fetchpush_noise_grid
    from latentpi_lite.experiments.fetchpush import table3 as fetchpush_table3
    from latentpi_lite.experiments.fetchpush import tables as fetchpush_tables
    from latentpi_lite.experiments.fetchpush import settings as fs

    records = committed_records("fetchpush")
    inputs = {json.dumps(record["job"]["inputs"]) for record in records}
    assert len(inputs) == 1, "the committed table jobs read one set of demonstration files"
    listed_inputs = dict(map(tuple, json.loads(inputs.pop())))
    # the demonstration files are not committed
    monkeypatch.setattr(fetchpush_job, "job_inputs", lambda settings, results_dir: dict(listed_inputs))
    settings = fs.sweep_settings("full")
    results = REPO / "results" / "full"
    jobs = (fetchpush_tables.table_jobs(settings, results) + fetchpush_table3.table_3_jobs(settings, results)
            + fetchpush_noise_grid.calibration_jobs(settings, results))
    # every listed job is committed (3 more records are the earlier 6 k-update calibration's BC models)
    missing = {job_key(job) for job in jobs} - {record["key"] for record in records}
    assert not missing and len(jobs) >= 83
    expert = fetchpush_table3.expert_job(settings)
    assert [job_key(expert)] == [record["key"] for record in committed_records("fetchpush_reference")]


def test_the_committed_training_study_records_carry_the_registered_code_version():
    from latentpi_lite.experiments.fetchpush import study as training_study

    version = code_versions.code_version(training_study.EXPERIMENT, training_study.CODE_VERSION,
                                         training_study.CODE_ROOTS)
    assert version == training_study.CODE_VERSION
    for record in committed_records("training_study"):
        assert job_key(Job.from_fields(dict(record["job"], code_version=version))) == record["key"]


def test_unregistered_code_gets_a_source_version_and_a_malformed_registry_names_its_path(tmp_path, caplog):
    roots = ("latentpi_lite.experiments.fetchpush.job",)
    registry = tmp_path / "code_versions.json"
    with caplog.at_level("WARNING", logger="latentpi_lite.runner.code_versions"):
        version = code_versions.code_version("probe_experiment", 7, roots, registry)
    assert code_versions.is_source_version(version) and version.endswith(code_versions.fingerprint(roots))
    assert "probe_experiment" in caplog.text and "not registered" in caplog.text
    code_versions.register({"probe_experiment": (7, roots)}, registry)
    assert code_versions.code_version("probe_experiment", 7, roots, registry) == 7
    assert code_versions.is_source_version(code_versions.code_version("probe_experiment", 8, roots, registry))
    assert "latentpi_lite.core.train" in json.loads(registry.read_text())["probe_experiment"]["modules"]
    Job(experiment="e", task="t", method="m", n_skills=None, data_fraction=1.0, seed=0, profile="quick",
        code_version=version)
    with pytest.raises(ValueError, match="code_version"):
        Job(experiment="e", task="t", method="m", n_skills=None, data_fraction=1.0, seed=0, profile="quick",
            code_version="source-xyz")
    registry.write_text("{ truncated")
    with pytest.raises(ValueError, match=str(registry)):
        code_versions.read_registry(registry)


#: Run in a copy of the package: list one quick table job, run it, print its key, how many jobs
#: were computed and the validation loss it reached.
_RUN_ONE_JOB = textwrap.dedent("""
    import json, logging, sys
    from latentpi_lite.experiments.fetchpush import job as fetchpush_job
    from latentpi_lite.experiments.fetchpush import settings as fs
    from latentpi_lite.experiments.fetchpush import tables as ft
    from latentpi_lite.runner import sweep
    from latentpi_lite.runner.jobs import job_key
    settings = fs.sweep_settings("quick")
    folder = sys.argv[1]
    fetchpush_job.ensure_demonstrations(settings, folder)
    job = ft.table_job("bc", None, 1.0, 0, settings, fetchpush_job.job_inputs(settings, folder))
    results = sweep.run_jobs([job], fetchpush_job.job_function(folder), folder, n_jobs=1, progress=False,
                             check_result=fetchpush_job.check_fetchpush_result)
    print(json.dumps({"key": job_key(job), "computed": results.n_computed,
                      "loss": results[0]["result"]["best_val_loss"]}))
""")


def _run_in(tree: Path, results: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), LATENTPI_QUICK="1")
    env.pop("LATENTPI_PROFILE", None)
    done = subprocess.run([sys.executable, "-c", _RUN_ONE_JOB, str(results)], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _edit(tree: Path, relative: str, old: str, new: str) -> None:
    path = tree / "latentpi_lite" / relative
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} not once in {path}"
    path.write_text(text.replace(old, new))


def test_an_edited_trainer_constant_recomputes_the_job_and_an_edited_comment_does_not(tmp_path):
    original, edited, commented = (tmp_path / name for name in ("original", "edited", "commented"))
    for tree in (original, edited, commented):
        shutil.copytree(REPO / "latentpi_lite", tree / "latentpi_lite",
                        ignore=shutil.ignore_patterns("__pycache__"))
    _edit(edited, "core/train.py", "learning_rate: float = 1e-3", "learning_rate: float = 5e-2")
    _edit(commented, "core/train.py", "learning_rate: float = 1e-3",
          "learning_rate: float = 1e-3  # a new comment")
    _edit(commented, "core/train.py", '"""The generic, task-agnostic trainer',
          '"""The generic (edited docstring), task-agnostic trainer')
    results = tmp_path / "results"

    first = _run_in(original, results)
    assert first["computed"] == 1
    assert _run_in(commented, results) == dict(first, computed=0)       # same key: served from the cache
    changed = _run_in(edited, results)
    assert changed["key"] != first["key"] and changed["computed"] == 1          # recomputed under its own key
    assert _run_in(original, results) == dict(first, computed=0)        # undoing the edit finds the cache
