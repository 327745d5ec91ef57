"""FetchPush experiments: the job function at tiny sizes, resume after a killed job, the noise grid
and AUC against hand-computed values, table rendering beside the paper, shared cells, data errors,
the noise protocol's and Table III's entries of a result, the noise curves' CSV.

Every test builds its own tiny settings and results folder, so nothing depends on the profile's sizes.
"""

import csv
import dataclasses
import io
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pathlib import Path

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.experiments import paper
from latentpi_lite.runner import sweep
from latentpi_lite.runner.jobs import Job, job_fields, job_key
from latentpi_lite.tasks.fetchpush import (
    demonstrations as fetchpush_demos, disturbances as fetchpush_disturbances, env as fetchpush_env,
    evaluation as fetchpush_eval
)
from latentpi_lite.core import metrics
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import protocol as fetchpush_protocol
from latentpi_lite.experiments.fetchpush import figures as fetchpush_figures
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.fetchpush import job as fetchpush_job
from latentpi_lite.experiments.profiles import replace_fields
from latentpi_lite.experiments.stage import StageOutput

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)


@pytest.fixture(scope="module")
def tiny_results(tmp_path_factory):
    """A results folder holding the tiny demonstration files (collected once for this module)."""
    results = tmp_path_factory.mktemp("fetchpush_results")
    paths = fetchpush_job.ensure_demonstrations(TINY, results)
    return results, paths


@pytest.fixture
def in_results(tiny_results):
    """``(results folder, {split: path}, the jobs' input hashes)`` of the tiny demonstrations."""
    results, paths = tiny_results
    return results, paths, fetchpush_job.job_inputs(TINY, results)


#: The input hashes of jobs that are listed, never run (no demonstration files behind them).
NO_FILES: dict = {}
#: A results folder that holds no demonstrations (jobs listed there name them None).
NO_FILES_DIR = Path(__file__).parent / "no_such_results_folder"


# ----------------------------------------------------------------------------- noise grid, AUC

def test_noise_grid_starts_clean_and_increases():
    levels = np.asarray(fs.sweep_settings("full").evaluation.noise_levels)
    assert levels[0] == 0.0 and np.all(np.diff(levels) > 0) and len(levels) >= 4
    assert fs.sweep_settings("quick").evaluation.noise_levels[0] == 0.0
    with pytest.raises(ValueError, match="start at 0"):
        replace_fields(TINY, {"evaluation.noise_levels": (0.001, 0.01)})
    with pytest.raises(ValueError, match="increasing"):
        replace_fields(TINY, {"evaluation.noise_levels": (0.0, 0.02, 0.01)})


def test_auc_matches_a_hand_computed_example():
    # trapezoids: (80 + 40) / 2 * 0.001 + (40 + 0) / 2 * 0.002 = 0.1; / span 0.003 -> 33.33 %
    assert metrics.robustness_auc([0.0, 0.001, 0.003], [80.0, 40.0, 0.0]) == pytest.approx(100 / 3)
    # a flat curve's AUC is its success rate; uneven spacing weighs the wider interval more
    assert metrics.robustness_auc([0.0, 0.01, 0.03], [50.0, 50.0, 50.0]) == pytest.approx(50.0)
    assert metrics.robustness_auc([0.0, 0.01, 0.03], [100.0, 100.0, 0.0]) == pytest.approx(100 * (0.01 + 0.01) / 0.03)


# ----------------------------------------------------------------------------- the job function

def test_job_trains_evaluates_and_is_deterministic(in_results):
    results, _, inputs = in_results
    job = ef.make_job("latent_pi", 3, 1.0, seed=0, settings=TINY, inputs=inputs)
    result = fetchpush_job.run_fetchpush_job(job, results)
    again = fetchpush_job.run_fetchpush_job(job, results)
    assert result == {**again, "train_wall_time_s": result["train_wall_time_s"],
                      "eval_wall_time_s": result["eval_wall_time_s"]}        # same seed -> same numbers
    assert result["noise_levels"] == list(TINY.evaluation.noise_levels)
    assert len(result["success_percent_per_level"]) == len(TINY.evaluation.noise_levels)
    assert len(result["clean_success"]) == TINY.evaluation.n_test_episodes
    assert result["success_percent"] == pytest.approx(100 * np.mean(result["clean_success"]))
    assert result["success_percent"] == result["success_percent_per_level"][0]
    # the AUC is the trapezoid rule over the grid, divided by the span (brute force here)
    levels, rates = TINY.evaluation.noise_levels, result["success_percent_per_level"]
    area = sum((rates[i] + rates[i + 1]) / 2 * (levels[i + 1] - levels[i]) for i in range(len(levels) - 1))
    assert result["robustness_auc"] == pytest.approx(area / (levels[-1] - levels[0]))
    assert result["n_train_episodes"] == 3 and result["n_epochs"] == 1 and result["device"] == "cpu"
    assert result["validation_action_mse"] > 0
    # the noise protocol: units of each channel's std over all the training demonstrations, on the
    # channels above the floor (the blocked fingers, the block's and goal's height are left out)
    train = fetchpush_demos.load_demonstrations(in_results[1]["train"])
    np.testing.assert_allclose(result["noise_channel_std"], train.observations.astype(np.float64).std(axis=0))
    assert result["noise_units"] == "training_std" and result["noise_channel_floor"] == fetchpush_eval.NOISE_CHANNEL_FLOOR
    assert result["noise_channels"] == [i for i, std in enumerate(result["noise_channel_std"]) if std > 0.00316]
    assert not {5, 9, 10, 23, 24, 27} & set(result["noise_channels"])
    assert {0, 1, 3, 4, 6, 7, 25, 26} <= set(result["noise_channels"])
    # not a Table III cell (C = 3): no disturbances run, the entries are empty
    assert result["disturbance_levels"] == {} and result["disturbance_success_percent"] == {}
    assert fetchpush_job.check_fetchpush_result(job_fields(job), json.loads(json.dumps(result))) == []


def test_data_fraction_takes_the_first_episodes():
    assert [fetchpush_job.n_episodes_for_fraction(f, 400) for f in layout.DATA_FRACTIONS] == [100, 200, 300, 400]
    assert fetchpush_job.n_episodes_for_fraction(0.25, 3) == 1
    with pytest.raises(ValueError, match="data_fraction"):
        fetchpush_job.n_episodes_for_fraction(0.0, 10)


def test_bad_jobs_and_settings_are_refused():
    with pytest.raises(ValueError, match="method must be one of"):
        ef.make_job("lstm", 3, 1.0, 0, TINY, NO_FILES)
    with pytest.raises(ValueError, match="BC has no skills"):
        ef.make_job("bc", 5, 1.0, 0, TINY, NO_FILES)
    with pytest.raises(ValueError, match="BC has no skills"):
        ef.make_job("latent_p", None, 1.0, 0, TINY, NO_FILES)
    with pytest.raises(ValueError, match="max_epochs"):
        replace_fields(TINY, {"train.max_epochs": 0})
    job = Job(experiment=ef.EXPERIMENT, task=ef.TASK, method="bc", n_skills=None, data_fraction=1.0,
                    seed=0, profile="quick", params={"n_train_demos": 3})
    with pytest.raises(ValueError, match="missing"):
        fs.FetchPushSettings.from_job(job)


# ----------------------------------------------------------------------------- dataset files

def test_missing_or_corrupt_dataset_files_raise_with_the_path(tmp_path, monkeypatch, caplog):
    train_path = fetchpush_job.demonstrations_path("train", TINY.data.n_train_demos, tmp_path)
    with pytest.raises(ValueError, match=f"{train_path}.*no such demonstration file"):
        fetchpush_job.load_job_demonstrations("train", TINY, tmp_path)
    job = ef.make_job("bc", None, 1.0, 0, TINY, fetchpush_job.job_inputs(TINY, tmp_path))
    with pytest.raises(ValueError, match="no such demonstration file"):
        fetchpush_job.run_fetchpush_job(job, tmp_path)
    train_path.parent.mkdir(parents=True)
    train_path.write_bytes(b"not an npz at all")
    with pytest.raises(ValueError, match=f"{train_path}.*not a readable"):
        fetchpush_job.load_job_demonstrations("train", TINY, tmp_path)
    with caplog.at_level("WARNING", logger=fetchpush_job.__name__):
        fetchpush_job.ensure_demonstrations(TINY, tmp_path)           # a corrupt file is named and collected again
    assert f"{train_path}: not a readable" in caplog.text
    assert fetchpush_demos.load_demonstrations(train_path).n_episodes == TINY.data.n_train_demos
    with pytest.raises(ValueError, match="split must be"):
        fetchpush_job.demonstrations_path("test", 3, tmp_path)


def test_a_file_with_the_wrong_episode_count_is_refused(in_results, tmp_path):
    _, paths, _ = in_results
    wrong = fetchpush_job.demonstrations_path("validation", TINY.data.n_validation_demos, tmp_path)
    demos = fetchpush_demos.load_demonstrations(paths["train"])          # 3 episodes where 1 is expected
    fetchpush_demos.save_demonstrations(demos, wrong)
    with pytest.raises(ValueError, match="holds 3 episodes, expected 1"):
        fetchpush_job.load_job_demonstrations("validation", TINY, tmp_path)


def test_demonstrations_are_collected_once_from_disjoint_seed_ranges(in_results):
    results, paths, _ = in_results
    train = fetchpush_demos.load_demonstrations(paths["train"])
    validation = fetchpush_demos.load_demonstrations(paths["validation"])
    assert train.n_episodes == 3 and validation.n_episodes == 1
    assert all(seed in fetchpush_env.TRAIN_SEEDS for seed in train.seeds)
    assert all(seed in fetchpush_env.VALIDATION_SEEDS for seed in validation.seeds)
    before = paths["train"].stat().st_mtime_ns
    fetchpush_job.ensure_demonstrations(TINY, results)                           # exists: checked, not rewritten
    assert paths["train"].stat().st_mtime_ns == before


# ----------------------------------------------------------------------------- resume after a kill

KILLED_SWEEP = textwrap.dedent("""
    import os, signal, sys
    from latentpi_lite.experiments.fetchpush import job as fetchpush_job
    from latentpi_lite.experiments.fetchpush import settings as fs
    from latentpi_lite.experiments.fetchpush import tables as ef
    from latentpi_lite.runner import sweep
    from latentpi_lite.runner.jobs import Job
    from latentpi_lite.tasks.fetchpush import evaluation as fetchpush_eval
    settings = __import__("dataclasses").replace(fs.FetchPushSettings.from_job(
        Job.from_fields(__import__("json").loads(sys.argv[1]))), n_seeds=2)
    real_curve = fetchpush_eval.evaluate_noise_curve
    def dies_in_evaluation(policy, levels, n_episodes, seed, **options):
        if os.environ.get("KILL_DURING") == str(len([n for n in os.listdir(sys.argv[2]) if n.endswith(".json")])):
            os.kill(os.getpid(), signal.SIGKILL)         # mid-job: trained, not yet evaluated
        return real_curve(policy, levels, n_episodes, seed, **options)
    fetchpush_eval.evaluate_noise_curve = dies_in_evaluation
    results = sys.argv[3]
    inputs = fetchpush_job.job_inputs(settings, results)
    jobs = [ef.make_job("latent_p", 2, 1.0, seed, settings, inputs) for seed in (0, 1)]
    sweep.run_jobs(jobs, fetchpush_job.job_function(results), results, n_jobs=1, progress=False)
""")


def test_resume_after_a_job_is_killed_mid_way(in_results, tmp_path):
    results, _, inputs = in_results
    experiment_dir = results / ef.EXPERIMENT
    experiment_dir.mkdir(exist_ok=True)
    for stale in experiment_dir.glob("*.json"):
        stale.unlink()
    jobs = [ef.make_job("latent_p", 2, 1.0, seed, TINY, inputs) for seed in (0, 1)]
    env = {**os.environ, "KILL_DURING": "1", "OMP_NUM_THREADS": "1"}
    job_json = json.dumps(job_fields(jobs[0]))
    killed = subprocess.run([sys.executable, "-c", KILLED_SWEEP, job_json, str(experiment_dir), str(results)], env=env,
                            capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr[-2000:]             # SIGKILL: nothing could clean up
    written = sorted(experiment_dir.glob("*.json"))
    assert [path.name for path in written] == [f"{job_key(jobs[0])}.json"]   # no partial file
    # the killed job's claim is left behind (its owner is dead: a stale claim)
    assert [path.name for path in experiment_dir.glob("*.claim")] == [f"{job_key(jobs[1])}.claim"]
    first_record = written[0].read_text()

    rerun = sweep.run_jobs(jobs, fetchpush_job.job_function(results), results, n_jobs=1, progress=False)
    assert (rerun.n_computed, rerun.n_cached) == (1, 1)              # only the killed job runs again
    assert not list(experiment_dir.glob("*.claim"))                 # the stale claim was broken
    assert written[0].read_text() == first_record                   # the finished one is untouched
    assert [record["job"]["seed"] for record in rerun] == [0, 1]
    again = sweep.run_jobs(jobs, fetchpush_job.job_function(results), results, n_jobs=1, progress=False)
    assert (again.n_computed, again.n_cached) == (0, 2)


# ----------------------------------------------------------------------------- tables

def test_shared_cells_are_one_job(tmp_path):
    settings = fs.sweep_settings("quick")
    all_jobs = ef.table_jobs(settings, tmp_path, layout.TABLES)
    keys = [job_key(job) for job in all_jobs]
    assert len(keys) == len(set(keys))
    # Ia: 3 methods x 4 C; Ib: 4 methods x 4 fractions; shared: MDN(10), P(20), PI(20) at 100 %;
    # IIa, IIb: the same models as Ia, Ib (IIa's BC row is Ib's BC at 100 %)
    assert len(all_jobs) == (12 + 16 - 3) * settings.n_seeds
    assert set(ef.table_jobs(settings, tmp_path, ["table_2a", "table_2b"])) == set(all_jobs)
    per_table = {table: {job_key(job) for job in ef.table_jobs(settings, tmp_path, table)} for table in layout.TABLES}
    inputs = fetchpush_job.job_inputs(settings, tmp_path)
    pi_20 = {job_key(ef.table_job("latent_pi", 20, 1.0, seed, settings, inputs)) for seed in range(settings.n_seeds)}
    bc_100 = {job_key(ef.table_job("bc", None, 1.0, seed, settings, inputs)) for seed in range(settings.n_seeds)}
    assert all(pi_20 <= keys for keys in per_table.values())
    assert bc_100 <= per_table["table_1b"] and bc_100 <= per_table["table_2a"] and bc_100 <= per_table["table_2b"]
    assert per_table["table_2a"] == per_table["table_1a"] | bc_100
    assert len(per_table["table_1a"] & per_table["table_1b"]) == 3 * settings.n_seeds


def hand_made_records(table, settings, value):
    """Records as the sweep would return them, with ``value(cell, seed)`` as every metric."""
    records = []
    for cell in ef.table_cells(table):
        for seed in range(settings.n_seeds):
            job = ef.table_job(cell.method, cell.n_skills, cell.data_fraction, seed, settings, NO_FILES)
            v = value(cell, seed)
            records.append({"key": job_key(job), "job": job_fields(job),
                            "result": {"success_percent": v, "robustness_auc": v / 2,
                                       "success_percent_per_level": [v, v / 2]}})
    return records


def test_tables_put_our_mean_and_std_beside_the_paper(tmp_path):
    settings = TINY                                                  # 2 seeds
    records = hand_made_records("table_1a", settings, lambda cell, seed: 50.0 + 10 * seed + cell.column / 10)
    data = ef.build_table("table_1a", records, settings)
    assert data.rows == ["MDN", "Latent P controllers", "Latent PI controllers"]
    assert data.values[("Latent PI controllers", 20)] == {0: 52.0, 1: 62.0}
    markdown = ef.render_markdown(data, settings)
    # mean of 52 and 62 = 57, sample std = 10 / sqrt(2) = 7.07; the paper's PI at C = 20: 87.20 ± 1.02
    pi_line = next(line for line in markdown.splitlines() if line.startswith("| Latent PI controllers"))
    cells = [cell.strip() for cell in pi_line.strip("|").split("|")]
    assert cells[3] == "**57.00 ± 7.07** (87.20 ± 1.02)"
    assert cells[4] == "**65.00 ± 7.07** (87.67 ± 2.39)"
    assert "| method | C = 5 | C = 10 | C = 20 | C = 100 |" in markdown

    rows = list(csv.DictReader(io.StringIO(ef.render_csv(data))))
    assert len(rows) == 12
    row = next(r for r in rows if r["row"] == "MDN" and float(r["column"]) == 100)
    assert (float(row["seed_0"]), float(row["seed_1"])) == (60.0, 70.0)
    assert float(row["our_mean"]) == 65.0 and float(row["our_std"]) == pytest.approx(np.std([60, 70], ddof=1), abs=1e-4)
    assert (float(row["paper_mean"]), float(row["paper_std"])) == (69.00, 3.30)

    ctx = RunContext("quick", tmp_path, tmp_path / "results", command="test")
    paths = ef.write_table("table_1a", records, settings, ctx)
    assert [p.name for p in paths] == ["table_1a.md", "table_1a.csv"]
    for path in paths:
        record = json.loads((tmp_path / f"{path.name}.provenance.json").read_text())
        assert record["command"] == "test" and record["settings"]["n_seeds"] == 2


def test_table_2a_repeats_bc_and_reads_the_auc():
    settings = TINY
    records = hand_made_records("table_2a", settings, lambda cell, seed: 40.0 + seed)
    data = ef.build_table("table_2a", records, settings)
    assert data.rows[0] == "BC"
    assert {column: data.values[("BC", column)][0] for column in layout.SKILL_COUNTS} == {c: 20.0 for c in layout.SKILL_COUNTS}
    assert data.paper[("BC", 100)] == (55.26, 3.61)
    # a missing seed is an error that names the cell, not a silently smaller mean
    with pytest.raises(ValueError, match="no result for BC at 5 .seed 1"):
        ef.build_table("table_2a", [r for r in records if not (r["job"]["method"] == "bc" and r["job"]["seed"] == 1)],
                       settings)
    with pytest.raises(ValueError, match="table must be one of"):
        ef.table_cells("table_3")


def test_paper_values_are_the_papers_tables():
    # Spot checks against the paper's printed Tables I and II, and the layout the tables rely on.
    assert ef.PAPER_VALUES["table_1a"][("Latent PI controllers", "latent_pi")][20] == (87.20, 1.02)
    assert ef.PAPER_VALUES["table_1b"][("BC", "bc")][0.25] == (59.09, 2.55)
    assert ef.PAPER_VALUES["table_2a"][("MDN", "mdn")][100] == (53.49, 4.20)
    assert ef.PAPER_VALUES["table_2b"][("Latent P controllers (20)", "latent_p")][1.0] == (64.51, 3.74)
    for table in layout.TABLES:
        columns = layout.SKILL_COUNTS if layout.TABLE_SPECS[table]["axis"] == "n_skills" else layout.DATA_FRACTIONS
        for (row, method), cells in ef.PAPER_VALUES[table].items():
            assert method in methods.METHODS, (table, row)
            assert tuple(cells) == columns, (table, row)


def test_a_malformed_paper_file_names_the_path_and_entry(tmp_path):
    data = json.loads(paper.PAPER_TABLES_PATH.read_text())
    data["table_1a_success_vs_skills"]["rows"]["MDN"][0] = [79.08]
    bad = tmp_path / "paper_tables.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"paper_tables\.json: table_1a_success_vs_skills row 'MDN'"):
        paper.table_values("table_1a", bad)
    data["table_1a_success_vs_skills"]["rows"]["MDN"][0] = [79.08, 2.70]
    data["claims"] = data["claims"][:4]
    bad.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="5 non-empty strings"):
        paper.claims(bad)
    with pytest.raises(ValueError, match="table must be one of"):
        paper.table_values("table_3")


def test_noise_curves_collect_every_seed():
    settings = TINY
    records = hand_made_records("table_1a", settings, lambda cell, seed: 10.0 * (seed + 1))
    records += hand_made_records("table_1b", settings, lambda cell, seed: 10.0 * (seed + 1))
    curves = ef.noise_curves(records, settings)
    assert set(curves) == {"BC", "MDN (C=10)", "latent P (C=20)", "latent PI (C=20)",
                           "latent PI (C=5)", "latent PI (C=10)", "latent PI (C=100)"}
    np.testing.assert_array_equal(curves["latent PI (C=20)"]["success"], [[10.0, 5.0], [20.0, 10.0]])
    figure = fetchpush_figures.plot_noise_curves(curves)
    assert len(figure.axes) == 2 and len(figure.axes[0].lines) == 4 and len(figure.axes[1].lines) == 4


def test_random_policy_is_seeded():
    a, b = fetchpush_figures.RandomPolicy(3), fetchpush_figures.RandomPolicy(3)
    obs = np.zeros((4, fetchpush_env.OBS_DIM), dtype=np.float32)
    first = a.act(obs)
    np.testing.assert_array_equal(first, b.act(obs))
    assert first.shape == (4, 3) and np.all(np.abs(first) <= 1) and not np.array_equal(first, a.act(obs))
    with pytest.raises(ValueError, match="seed"):
        fetchpush_figures.RandomPolicy(-1)


def test_reproduce_knows_the_table_stages_and_passes_jobs(monkeypatch):
    from latentpi_lite.pipeline import reproduce

    stages = reproduce.stage_functions()
    assert [name for name in stages if name.startswith("table_")] in (list(layout.TABLES), [*layout.TABLES, "table_3"])
    assert reproduce.parse_only("table_2b,table_1a", list(stages)) == ["table_1a", "table_2b"]
    args = reproduce.build_parser().parse_args(["reproduce", "--only", "table_1a", "--jobs", "2"])
    assert (args.only, args.jobs) == ("table_1a", 2)
    assert reproduce.build_parser().parse_args(["reproduce"]).jobs == 1
    seen = {}

    def fake_stage(ctx):                                   # the stage passes ctx.sweep_args() to its sweeps
        seen.update(profile=ctx.profile, sweep_args=ctx.sweep_args())
        return StageOutput([])

    monkeypatch.setattr(ef, "table_1a", fake_stage)
    assert reproduce.main(["reproduce", "--profile", "quick", "--only", "table_1a", "--jobs", "2",
                           "--backend", "dask"]) == 0
    assert seen["profile"] == "quick"
    assert {k: v for k, v in seen["sweep_args"].items() if k != "results_dir"} == \
        {"n_jobs": 2, "backend": "dask", "scheduler_address": None, "log": []}
    with pytest.raises(SystemExit):
        reproduce.main(["reproduce", "--only", "table_1a", "--jobs", "0"])


def test_job_params_leave_out_what_a_method_does_not_use():
    """Changing the integral window re-runs only latent PI; changing the KL weight not BC or MDN."""
    other_window = replace_fields(TINY, {"model.integral_window": TINY.model.integral_window + 1})
    other_kl = replace_fields(TINY, {"model.kl_latent_weight": 0.5})
    other_action_weight = replace_fields(TINY, {"model.action_weight": 3.0})
    for method, n_skills in (("bc", None), ("mdn", 2), ("latent_p", 2), ("latent_pi", 2)):
        key = job_key(ef.make_job(method, n_skills, 1.0, 0, TINY, NO_FILES))
        window_key = job_key(ef.make_job(method, n_skills, 1.0, 0, other_window, NO_FILES))
        kl_key = job_key(ef.make_job(method, n_skills, 1.0, 0, other_kl, NO_FILES))
        assert (key != window_key) == (method == "latent_pi"), method
        assert (key != kl_key) == (method in ("latent_p", "latent_pi")), method
        action_weight_key = job_key(ef.make_job(method, n_skills, 1.0, 0, other_action_weight, NO_FILES))
        assert (key != action_weight_key) == (method in ("latent_p", "latent_pi")), method
        # Only the ELBO-trained heads get the weight; BC's and MDN's objectives have no action term.
        model_cfg = fetchpush_job.model_config(method, n_skills or 1, other_action_weight)
        assert model_cfg.action_weight == (3.0 if method in ("latent_p", "latent_pi") else 1.0), method
        job = ef.make_job(method, n_skills, 1.0, 0, TINY, NO_FILES)
        params = dict(job.params)
        reads = set(methods.METHODS[method].reads)
        assert set(params) == {name for name in TINY.as_params()
                               if name in reads or name.startswith(("data.", "evaluation."))}
        assert "model.integral_window" in params if method == "latent_pi" else "model.integral_window" not in params
        settings = fs.FetchPushSettings.from_job(job)        # the unread fields take the defaults
        assert {name: settings.as_params()[name] for name in params} == params

        def read(config, part):                              # what the method's job trains with
            return {name: value for name, value in dataclasses.asdict(config).items() if f"{part}.{name}" in reads}

        assert (read(fetchpush_job.model_config(method, n_skills, settings), "model")
                == read(fetchpush_job.model_config(method, n_skills, TINY), "model"))
        assert (read(fetchpush_job.train_config(method, 0, settings), "train")
                == read(fetchpush_job.train_config(method, 0, TINY), "train"))
    with pytest.raises(ValueError, match="select_by"):
        replace_fields(TINY, {"train.select_by": "accuracy"})
    with pytest.raises(ValueError, match="action_weight"):
        replace_fields(TINY, {"model.action_weight": 0.0})


# ----------------------------------------------------------------------------- Table III's cells

def test_only_table_3_cells_carry_the_disturbance_grid():
    """Table Ib's 100 % cells (Table III) carry the grid; every other cell's job is make_job's."""
    settings = TINY
    jobs = ef.table_jobs(settings, NO_FILES_DIR, layout.TABLES)
    with_grid = {(job.method, job.n_skills) for job in jobs if fetchpush_protocol.DISTURBANCE_PARAM in dict(job.params)}
    assert with_grid == set(layout.DATA_FRACTION_SKILLS.items())
    for job in jobs:
        grid = dict(job.params).get(fetchpush_protocol.DISTURBANCE_PARAM)
        if grid is None:
            assert job == ef.make_job(job.method, job.n_skills, job.data_fraction, job.seed,
                                      settings.for_method(job.method), dict(job.inputs))
        else:
            assert job.data_fraction == 1.0 and dict(grid) == fetchpush_disturbances.DISTURBANCE_LEVELS
            rest, levels = fetchpush_protocol.split_disturbances(job)
            assert levels == fetchpush_disturbances.DISTURBANCE_LEVELS and fetchpush_protocol.DISTURBANCE_PARAM not in dict(rest.params)
            params = dict(rest.params)
            assert {name: fs.FetchPushSettings.from_job(rest).as_params()[name] for name in params} == params
    assert ef.is_disturbance_cell("latent_pi", 20, 1.0) and not ef.is_disturbance_cell("latent_pi", 20, 0.75)
    assert not ef.is_disturbance_cell("latent_pi", 10, 1.0) and ef.is_disturbance_cell("bc", None, 1.0)
    # another grid is another key, for those cells only
    other = ef.make_job("bc", None, 1.0, 0, settings, NO_FILES, disturbances={"sensor_offset": (0.01,)})
    assert job_key(other) != job_key(ef.table_job("bc", None, 1.0, 0, settings, NO_FILES))
    with pytest.raises(ValueError, match="unknown disturbance kinds"):
        ef.make_job("bc", None, 1.0, 0, settings, NO_FILES, disturbances={"wind": (0.1,)})


def test_each_method_trains_for_its_own_budget_in_the_tables():
    """Table jobs carry their method's budget as train.max_updates; the paper profile has one budget."""
    full = fs.sweep_settings("full")
    budgets = dict(full.method_updates)
    assert budgets == {"bc": 8000, "mdn": 8000, "latent_p": 6000, "latent_pi": 6000}
    for method, n_skills in layout.DATA_FRACTION_SKILLS.items():
        job = ef.table_job(method, n_skills, 0.5, 0, full, inputs={})
        assert dict(job.params)["train.max_updates"] == budgets[method]
        assert fs.FetchPushSettings.from_job(job).train.max_updates == budgets[method]
    assert full.budget_text() == "Adam updates per method: BC 8000, MDN 8000, latent P 6000, latent PI 6000"
    paper = fs.sweep_settings("paper")
    assert paper.method_updates == () and paper.budget_text() == "12000 Adam updates per model"
    assert {dict(ef.table_job(method, n_skills, 1.0, 0, paper, inputs={}).params)["train.max_updates"]
            for method, n_skills in layout.DATA_FRACTION_SKILLS.items()} == {fs.PAPER_UPDATES}
    # a budget changes only its method's keys
    more_bc = replace_fields(full, {"method_updates": (("bc", 9000), ("mdn", 8000))})
    for method, n_skills in layout.DATA_FRACTION_SKILLS.items():
        same = (job_key(ef.table_job(method, n_skills, 1.0, 0, more_bc, inputs={}))
                == job_key(ef.table_job(method, n_skills, 1.0, 0, full, inputs={})))
        assert same == (method != "bc"), method
    for bad in ((("bc", 0),), (("wizard", 100),), (("bc", 10), ("bc", 20)), ("bc",)):
        with pytest.raises(ValueError, match="method_updates"):
            replace_fields(full, {"method_updates": bad})


def test_the_paper_budget_is_the_last_checkpoint_of_the_studys_curves():
    """PAPER_UPDATES is a protocol choice (one budget for every method), tied to the study's curves:
    their last checkpoint, at or past every calibrated per-method budget."""
    from latentpi_lite.experiments.fetchpush import study_settings

    assert fs.PAPER_UPDATES == max(study_settings.study_settings("full").checkpoints)
    assert all(fs.PAPER_UPDATES >= updates for _, updates in fs.sweep_settings("full").method_updates)


def test_a_table_3_job_evaluates_every_kind_and_level(in_results):
    results, _, inputs = in_results
    job = ef.table_job("mdn", 10, 1.0, seed=0, settings=TINY, inputs=inputs)
    result = fetchpush_job.run_fetchpush_job(job, results)
    kinds = ["actuation_bias", "actuation_drift", "sensor_offset"]
    assert list(result["disturbance_levels"]) == kinds == list(result["disturbance_success_percent"])
    for kind in kinds:
        assert result["disturbance_levels"][kind] == list(fetchpush_disturbances.DISTURBANCE_LEVELS[kind])
        assert len(result["disturbance_success_percent"][kind]) == 3
        assert all(value in (0.0, 50.0, 100.0) for value in result["disturbance_success_percent"][kind])
    assert fetchpush_job.check_fetchpush_result(job_fields(job), json.loads(json.dumps(result))) == []


def protocol_result(job):
    """A well-formed result for ``job`` with the protocol's and Table III's entries."""
    params = dict(job.params)
    levels = list(params["evaluation.noise_levels"])
    grid = {kind: list(kind_levels) for kind, kind_levels in params.get(fetchpush_protocol.DISTURBANCE_PARAM, ())}
    std = [0.05] * 28
    std[5] = 0.0005
    return {"success_percent": 50.0, "robustness_auc": 25.0, "noise_levels": levels,
            "success_percent_per_level": [50.0] + [0.0] * (len(levels) - 1), "clean_success": [True, False],
            "clean_final_distance_m": [0.01, 0.2], "test_seed": 0, "validation_action_mse": 0.5, "best_epoch": 0,
            "n_epochs": 1, "best_val_loss": 1.0, "n_train_episodes": 3, "train_wall_time_s": 0.1,
            "eval_wall_time_s": 0.1, "device": "cpu", "torch_threads": 1, "noise_units": "training_std",
            "noise_channel_floor": 0.00316, "noise_channel_std": std, "noise_channels": [i for i in range(28) if i != 5],
            "disturbance_levels": grid, "disturbance_success_percent": {kind: [0.0] * len(v) for kind, v in grid.items()}}


def test_results_are_checked_against_the_protocol_and_the_grid():
    inputs = {name: None for name in fetchpush_job.INPUT_NAMES}
    grid_job = ef.table_job("latent_pi", 20, 1.0, 0, TINY, inputs)
    plain_job = ef.table_job("latent_pi", 5, 1.0, 0, TINY, inputs)
    for job in (grid_job, plain_job):
        assert fetchpush_job.check_fetchpush_result(job_fields(job), protocol_result(job)) == []
    good = protocol_result(grid_job)
    fields = job_fields(grid_job)
    bad = {
        "lacks disturbance": {key: value for key, value in good.items() if key != "disturbance_success_percent"},
        "kinds": {**good, "disturbance_levels": {"actuation_bias": [0.1, 0.2, 0.4]}},
        "levels": {**good, "disturbance_levels": {**good["disturbance_levels"], "sensor_offset": [0.005, 0.01, 0.03]}},
        "success rates for": {**good, "disturbance_success_percent": {**good["disturbance_success_percent"],
                                                                      "actuation_drift": [0.0, 0.0]}},
        "outside": {**good, "disturbance_success_percent": {**good["disturbance_success_percent"],
                                                            "actuation_bias": [0.0, 0.0, 101.0]}},
        "exceeds": {**good, "noise_channels": list(range(28))},
        "expected a list": {**good, "noise_channels": 3},
    }
    for problem, result in bad.items():
        problems = fetchpush_job.check_fetchpush_result(fields, result)
        assert problems and any(problem in text for text in problems), (problem, problems)
    # a job without a grid may not report disturbances
    assert fetchpush_job.check_fetchpush_result(job_fields(plain_job), {**protocol_result(plain_job),
                                                                   "disturbance_levels": good["disturbance_levels"]})


def test_noise_curves_csv_and_the_random_policy_line():
    records = hand_made_records("table_1a", TINY, lambda cell, seed: 10.0 * (seed + 1))
    records += hand_made_records("table_1b", TINY, lambda cell, seed: 10.0 * (seed + 1))
    curves = ef.noise_curves(records, TINY)
    random_curve = {"levels": np.array(TINY.evaluation.noise_levels), "success": np.array([[4.0, 4.0], [6.0, 6.0]])}
    rows = list(csv.DictReader(io.StringIO(ef.noise_curves_csv(curves | {ef.RANDOM_POLICY_LABEL: random_curve}))))
    assert len(rows) == (len(curves) + 1) * 2
    row = next(r for r in rows if r["method"] == "latent PI (C=20)" and float(r["noise_level"]) == 0.01)
    assert (float(row["mean"]), float(row["seed_0"]), float(row["seed_1"]), int(row["n_seeds"])) == (7.5, 5.0, 10.0, 2)
    assert float(row["std"]) == pytest.approx(np.std([5, 10], ddof=1), abs=1e-4)
    assert [float(r["mean"]) for r in rows if r["method"] == "random policy"] == [5.0, 5.0]
    figure = fetchpush_figures.plot_noise_curves(curves, random_curve)
    assert [len(axis.lines) for axis in figure.axes] == [5, 5]
    assert figure.axes[0].lines[-1].get_label() == "random policy"


def test_random_policy_curve_is_flat_and_seeded():
    curve = fetchpush_figures.random_policy_curve((0.0, 0.05, 0.1), n_episodes=2, n_seeds=2)
    assert curve["success"].shape == (2, 3) and np.all(curve["success"] == curve["success"][:, :1])
    again = fetchpush_figures.random_policy_curve((0.0, 0.05, 0.1), n_episodes=2, n_seeds=2)
    np.testing.assert_array_equal(curve["success"], again["success"])
