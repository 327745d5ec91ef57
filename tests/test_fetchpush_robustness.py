"""FetchPush robustness beyond Tables I-II: the noise grid's calibration rule on synthetic curves and
as a quick-profile stage, and Table III (disturbances): its jobs, the expert's job, rendering, the stage.

Each stage test runs in its own results and figures folders on the quick profile.
"""

import csv
import io
import json

import numpy as np
import pytest

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.core import metrics
from latentpi_lite.experiments.fetchpush import calibration as ng
from latentpi_lite.experiments.fetchpush import table3 as t3
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import protocol as fetchpush_protocol
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.profiles import replace_fields
from latentpi_lite.runner.jobs import Job, job_fields, job_key
from latentpi_lite.tasks.fetchpush import disturbances as fetchpush_disturbances

from fetchpush_tiny import TINY  # noqa: E402  (tests/ is on sys.path under pytest)

CANDIDATES = np.round(np.arange(41) * 0.01, 2)


@pytest.fixture
def folders(tmp_path):
    return tmp_path


@pytest.fixture
def ctx(tmp_path):
    """The quick profile's run context, writing under ``tmp_path`` (command ``test``)."""
    return RunContext("quick", tmp_path / "figures", tmp_path / "results", command="test")


#: Jobs listed, never run: no demonstration files behind their keys.
NO_FILES: dict = {}


# ----------------------------------------------------------------------------- the rule, synthetic

def test_the_paper_ratio_is_bc_auc_over_clean():
    assert ng.paper_bc_ratio() == pytest.approx(55.26 / 83.25)


def test_a_linear_fall_gets_the_top_level_the_ratio_asks_for():
    # success 80 (1 - 4x): any grid's trapezoid AUC / clean is exactly 1 - 2 L, so the target 0.66
    # asks for L = 0.17, and the inner levels are the candidates nearest 0.0425, 0.085, 0.1275
    curve = 80.0 * np.clip(1 - 4 * CANDIDATES, 0, None)
    choice = ng.calibrate_noise_grid(CANDIDATES, np.stack([0.95 * curve, 1.05 * curve]), target_ratio=0.66)
    assert choice.ok and choice.levels == (0.0, 0.04, 0.08, 0.13, 0.17)
    assert choice.auc_ratio == pytest.approx(0.66) and choice.first_level_fraction == pytest.approx(1 - 0.16)
    assert set(choice.levels) <= set(choice.candidates) and choice.bc_mean[0] == pytest.approx(80.0)


def brute_force_rule(candidates, mean, n_levels, target, min_first):
    """The rule, spelt out independently: every top level, grids of distinct nearest candidates."""
    best = None
    for top in range(1, len(candidates)):
        grid = []
        for target_level in np.linspace(0, candidates[top], n_levels):
            distances = np.abs(candidates[: top + 1] - target_level)
            grid.append(int(np.flatnonzero(distances <= distances.min() + 1e-12)[0]))
        if len(set(grid)) < n_levels:
            continue
        ratio = metrics.robustness_auc(candidates[grid], mean[grid]) / mean[0]
        if mean[grid[1]] / mean[0] >= min_first and (best is None or abs(ratio - target) < best[0] - 1e-15):
            best = (abs(ratio - target), tuple(candidates[grid]))
    return best[1]


@pytest.mark.parametrize("seed", range(6))
def test_the_rule_on_random_falling_curves(seed):
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.05, 0.3)
    per_seed = np.stack([rng.uniform(60, 90) * np.exp(-(CANDIDATES / scale) ** rng.uniform(0.7, 2.5))
                         + rng.uniform(0, 5) for _ in range(5)])
    choice = ng.calibrate_noise_grid(CANDIDATES, per_seed)
    mean = per_seed.mean(axis=0)
    assert choice.levels == brute_force_rule(CANDIDATES, mean, 5, ng.paper_bc_ratio(), 0.5)
    assert choice.first_level_fraction >= 0.5
    levels = np.array(choice.levels)
    assert choice.auc_ratio == pytest.approx(
        metrics.robustness_auc(levels, np.interp(levels, CANDIDATES, mean)) / mean[0])


def test_the_first_level_rule_can_bind():
    # On a falling curve with 5 levels a ratio near 0.66 already implies a first level above half
    # (else the ratio is at most 0.56), so the rule binds for a lower target: a cliff from 100 %
    # to 20 % after 0.04 and a target of 0.3 would put the first level past the cliff.
    curve = np.where(CANDIDATES <= 0.04, 100.0, 20.0)
    free = ng.calibrate_noise_grid(CANDIDATES, curve, target_ratio=0.3, min_first_fraction=0.0)
    ruled = ng.calibrate_noise_grid(CANDIDATES, curve, target_ratio=0.3)
    assert free.first_level_fraction == pytest.approx(0.2) and free.ok
    assert ruled.first_level_fraction == 1.0 and ruled.levels[1] <= 0.04
    assert not ruled.ok and "from the target" in ruled.problems[0]        # reported: no grid comes nearer


def test_what_the_data_does_not_allow_is_reported_not_raised():
    never = ng.calibrate_noise_grid(CANDIDATES, np.zeros(41))
    assert not never.ok and "clean success is 0" in never.problems[0] and never.levels[-1] == 0.4
    robust = ng.calibrate_noise_grid(CANDIDATES, np.full(41, 80.0))
    assert not robust.ok and "extend" in robust.problems[0] and robust.auc_ratio == pytest.approx(1.0)
    cliff = ng.calibrate_noise_grid(CANDIDATES, np.where(CANDIDATES == 0, 90.0, 10.0))
    assert not cliff.ok and "refine" in cliff.problems[0]


def test_bad_calibration_input_raises():
    for candidates, success, match in ((CANDIDATES + 0.01, np.ones(41), "start at 0"),
                                       (CANDIDATES, np.ones(40), "bc_success_percent"),
                                       (CANDIDATES, np.full(41, 101.0), "bc_success_percent"),
                                       (CANDIDATES[::-1], np.ones(41), "increasing")):
        with pytest.raises(ValueError, match=match):
            ng.calibrate_noise_grid(candidates, success)
    with pytest.raises(ValueError, match="n_levels"):
        ng.calibrate_noise_grid(CANDIDATES, np.ones(41), n_levels=1)
    with pytest.raises(ValueError, match="cannot hold"):
        ng.calibrate_noise_grid((0.0, 0.01, 0.02, 1.0), np.ones(4), n_levels=4)   # no evenly spread 4


# ----------------------------------------------------------------------------- the rule, a stage

def test_the_calibration_stage_on_the_quick_profile(folders, ctx):
    candidates = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
    output = ng.noise_grid(ctx, candidates=candidates)
    settings = fs.sweep_settings("quick")
    assert [path.name for path in output.files] == ["fetchpush_noise_grid.md", "fetchpush_noise_grid.csv"]
    records = output.records[ef.EXPERIMENT]
    assert [record["job"]["method"] for record in records] == ["bc"] * settings.n_seeds
    for record in records:
        assert record["result"]["noise_levels"] == list(candidates)
        assert fetchpush_protocol.DISTURBANCE_PARAM not in dict(Job.from_fields(record["job"]).params)
    rows = list(csv.DictReader(io.StringIO(output.files[1].read_text())))
    assert [float(row["noise_level"]) for row in rows] == list(candidates)
    per_seed = ng.bc_candidate_success(records)
    choice = ng.calibrate_noise_grid(candidates, per_seed)
    assert [float(row["noise_level"]) for row in rows if row["in_grid"] == "1"] == list(choice.levels)
    text = output.files[0].read_text()
    assert f"**Chosen grid: {list(choice.levels)}**" in text and "The profile's grid now" in text
    recorded = json.loads((folders / "figures" / "fetchpush_noise_grid.md.provenance.json").read_text())
    assert recorded["calibrated_noise_levels"] == list(choice.levels) and recorded["command"] == "test"
    again = ng.run_calibration(settings, ctx, candidates)
    assert (again.n_computed, again.n_cached) == (0, settings.n_seeds)      # cached, as sweep jobs


def test_calibrating_writes_the_grid_into_a_copy_of_the_data_and_the_settings_read_it(folders, ctx):
    import shutil

    from latentpi_lite.experiments.fetchpush import calibrated

    candidates = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
    path = shutil.copy(calibrated.CALIBRATION_PATH, folders / "calibration.json")
    before, package = path.read_text(), calibrated.CALIBRATION_PATH.read_text()
    with pytest.raises(ValueError, match="refusing to change fetchpush.noise_levels|rule was not met"):
        ng.calibrate(ctx, path=path, candidates=candidates)
    assert path.read_text() == before                                      # refused: nothing written
    assert ng.calibrate(ctx, path=path, allow_change=True, candidates=candidates) == path
    settings = fs.sweep_settings("quick")
    choice = ng.calibrate_noise_grid(candidates, ng.bc_candidate_success(ng.run_calibration(settings, ctx, candidates)))
    assert fs.sweep_settings("full", calibration_path=path).evaluation.noise_levels == choice.levels
    entry = json.loads(path.read_text())["entries"]["fetchpush.noise_levels"]
    assert entry["provenance"]["profile"] == "quick" and entry["provenance"]["command"] == "test"
    assert entry["provenance"]["measured"]["target_ratio"] == pytest.approx(ng.paper_bc_ratio())
    assert calibrated.CALIBRATION_PATH.read_text() == package              # the package's data untouched
    assert fs.sweep_settings("full").evaluation.noise_levels == (0.0, 0.14, 0.26, 0.4, 0.54)


# ----------------------------------------------------------------------------- Table III

def hand_made_records(settings, value):
    """Table III's records as the sweep would return them: ``value(row, seed, kind, level)`` %."""
    records = []
    for row, method, c in t3.rows():
        for seed in range(settings.table_3_seeds):
            job = ef.table_job(method, c, 1.0, seed, settings, NO_FILES)
            result = {"success_percent": value(row, seed, "clean", 0.0),
                      "disturbance_levels": {kind: list(levels) for kind, levels in fetchpush_disturbances.DISTURBANCE_LEVELS.items()},
                      "disturbance_success_percent": {kind: [value(row, seed, kind, level) for level in levels]
                                                      for kind, levels in fetchpush_disturbances.DISTURBANCE_LEVELS.items()}}
            records.append({"key": job_key(job), "job": job_fields(job), "result": result})
    return records


def expert_record(settings, rates=(100.0, 90.0, 50.0, 10.0)):
    job = t3.expert_job(settings)
    return {"key": job_key(job), "job": job_fields(job),
            "result": {"success_percent": rates[0],
                       "disturbance_levels": {k: list(v) for k, v in fetchpush_disturbances.DISTURBANCE_LEVELS.items()},
                       "disturbance_success_percent": {k: list(rates[1:]) for k in fetchpush_disturbances.DISTURBANCE_LEVELS}}}


def test_table_3_cells_are_table_1b_at_all_the_data(tmp_path):
    jobs = t3.table_3_jobs(TINY, tmp_path)
    assert {job_key(job) for job in jobs} <= {job_key(job) for job in ef.table_jobs(TINY, tmp_path, ["table_1b"])}
    assert len(jobs) == 4 * TINY.n_seeds
    # more seeds for Table III than for the other tables: Table Ib's models are its first seeds
    more = t3.table_3_jobs(replace_fields(TINY, {"table_3_seeds": 3}), tmp_path)
    table_1b = {job_key(job) for job in ef.table_jobs(TINY, tmp_path, ["table_1b"])}
    assert len(more) == 4 * 3 and [job_key(job) in table_1b for job in more] == [True, True, False] * 4
    assert fs.sweep_settings("full").table_3_seeds == 5 and fs.sweep_settings("paper").table_3_seeds == 5
    with pytest.raises(ValueError, match="table_3_seeds"):
        replace_fields(TINY, {"table_3_seeds": 0})
    assert [row for row, _, _ in t3.rows()] == ["BC", "MDN (10)", "latent P (20)", "latent PI (20)"]
    expert = t3.expert_job(TINY)
    assert expert.experiment == t3.REFERENCE_EXPERIMENT and dict(expert.params)[fetchpush_protocol.DISTURBANCE_PARAM] == \
        fetchpush_protocol.disturbance_param(fetchpush_disturbances.DISTURBANCE_LEVELS)


def test_table_3_renders_every_kind_and_level(folders, ctx):
    settings = TINY
    records = hand_made_records(settings, lambda row, seed, kind, level: 60.0 + 10 * seed - 100 * level)
    data = t3.build_table_3(records, expert_record(settings), settings)
    assert data.rows[-1] == t3.EXPERT_ROW and data.clean["BC"] == {0: 60.0, 1: 70.0}
    assert data.values[("latent PI (20)", "actuation_bias")] == {0: [50.0, 40.0, 20.0], 1: [60.0, 50.0, 30.0]}
    markdown = t3.render_markdown(data, settings)
    assert "| method | clean | b = 0.1 | b = 0.2 | b = 0.4 |" in markdown
    assert "| method | clean | d = 5 mm | d = 10 mm | d = 20 mm |" in markdown
    pi_lines = [line for line in markdown.splitlines() if line.startswith("| latent PI (20)")]
    assert len(pi_lines) == 3 and pi_lines[0] == "| latent PI (20) | 65.00 ± 7.07 | 55.00 ± 7.07 | 45.00 ± 7.07 | 25.00 ± 7.07 |"
    assert "| scripted expert (reference) | 100.00 | 90.00 | 50.00 | 10.00 |" in markdown
    rows = list(csv.DictReader(io.StringIO(t3.render_csv(data))))
    assert len(rows) == 5 * (1 + 9)
    row = next(r for r in rows if r["row"] == "MDN (10)" and r["kind"] == "sensor_offset" and r["level"] == "0.02")
    assert (float(row["our_mean"]), float(row["seed_0"]), float(row["seed_1"]), row["unit"]) == (63.0, 58.0, 68.0, "m")
    paths = t3.write_table_3(records, expert_record(settings), settings, ctx)
    assert [path.name for path in paths] == ["table_3.md", "table_3.csv"]
    recorded = json.loads((folders / "figures" / "table_3.md.provenance.json").read_text())
    assert recorded["disturbance_levels"]["sensor_offset"] == [0.005, 0.01, 0.02] and recorded["settings"]["n_seeds"] == 2


def test_table_3_names_missing_or_other_grid_results():
    records = hand_made_records(TINY, lambda *args: 50.0)
    with pytest.raises(ValueError, match=r"no result for latent P \(20\) \(seed 1\)"):
        t3.build_table_3([r for r in records if not (r["job"]["method"] == "latent_p" and r["job"]["seed"] == 1)],
                         expert_record(TINY), TINY)
    other = expert_record(TINY)
    other["result"]["disturbance_levels"]["sensor_offset"] = [0.01, 0.02, 0.04]
    with pytest.raises(ValueError, match="scripted expert .* was evaluated on"):
        t3.build_table_3(records, other, TINY)


def test_the_expert_job_is_checked():
    job = t3.expert_job(TINY)
    fields = job_fields(job)
    good = {**expert_record(TINY)["result"], "clean_success": [True, True], "test_seed": 0, "eval_wall_time_s": 1.0}
    assert t3.check_expert_result(fields, good) == []
    assert t3.check_expert_result(fields, {**good, "clean_success": [True]})
    assert t3.check_expert_result(fields, {**good, "success_percent": 50.0})
    assert t3.check_expert_result(fields, {key: value for key, value in good.items() if key != "disturbance_levels"})


def test_the_table_3_stage_on_the_quick_profile(folders, ctx):
    output = t3.table_3(ctx)
    settings = fs.sweep_settings("quick")
    assert [path.name for path in output.files] == ["table_3.md", "table_3.csv"]
    assert len(output.records[ef.EXPERIMENT]) == 4 * settings.n_seeds
    (expert,) = output.records[t3.REFERENCE_EXPERIMENT]
    assert expert["result"]["success_percent"] == 100.0          # the quick profile's two test episodes
    for record in output.records[ef.EXPERIMENT]:
        result = record["result"]
        assert list(result["disturbance_success_percent"]) == list(fetchpush_disturbances.DISTURBANCE_KINDS)
        assert result["disturbance_levels"] == {k: list(v) for k, v in fetchpush_disturbances.DISTURBANCE_LEVELS.items()}
    rows = list(csv.DictReader(io.StringIO(output.files[1].read_text())))
    assert len(rows) == 5 * 10 and {row["row"] for row in rows} >= {"BC", t3.EXPERT_ROW}
    # Table Ib reads the same jobs: nothing is trained again
    again = ef.run_tables(settings, ctx, ["table_1b"], progress=False)
    assert again.n_cached >= 4 * settings.n_seeds
