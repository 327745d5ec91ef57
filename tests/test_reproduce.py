import json

import pytest

from latentpi_lite.experiments.stage import StageOutput
from latentpi_lite.pipeline import reproduce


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
    assert set(run["stages"]) == {"notebook01"} and run["stages_run"] == ["notebook01"]
    assert run["stages"]["notebook01"]["jobs_computed"] is None     # no sweep in this stage


def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit) as exit_info:
        reproduce.main(["reproduce", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--profile", "--only", "--jobs", "--backend", "--scheduler-address", "--results"):
        assert option in text
    for name in ("notebook01", "notebook03", "table_1a", "table_2b", "fig2", "ur5", "report", "loky", "dask", "ray"):
        assert name in text


@pytest.mark.parametrize("argv, message", [
    (["--scheduler-address", "tcp://head:8786"], "needs --backend dask or ray"),
    (["--backend", "spark"], "invalid choice"),
    (["--jobs", "0"], "non-zero"),
])
def test_bad_options_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        reproduce.main(["reproduce", "--only", "notebook01", *argv])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_results_option_must_be_a_folder(tmp_path, capsys):
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("x")
    with pytest.raises(SystemExit):
        reproduce.main(["reproduce", "--only", "notebook01", "--results", str(not_a_folder)])
    assert f"--results '{not_a_folder}' exists and is not a folder" in capsys.readouterr().err


@pytest.mark.parametrize("make_results, message", [
    (lambda tmp: "", "empty path"),
    (lambda tmp: (tmp / "file").write_text("x") and str(tmp / "file" / "cache"), "cannot be created"),
    (lambda tmp: "/proc", "is not writable"),                  # read-only, even for root
])
def test_results_folder_is_probed_before_any_work(tmp_path, monkeypatch, capsys, make_results, message):
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path / "figures"))
    results = make_results(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        reproduce.main(["reproduce", "--only", "notebook01", "--results", results])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--results" in err and message in err
    assert not (tmp_path / "figures" / "reproduce_run.provenance.json").exists()     # nothing ran


@pytest.mark.parametrize("variable", ["LATENTPI_FIGURES_DIR", "LATENTPI_RESULTS_DIR"])
def test_output_env_vars_must_name_folders(tmp_path, monkeypatch, capsys, variable):
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path / "figures"))
    monkeypatch.setenv(variable, str(tmp_path / "file"))
    with pytest.raises(SystemExit) as exit_info:
        reproduce.main(["reproduce", "--only", "notebook01"])
    assert exit_info.value.code == 2
    assert f"${variable} '{tmp_path / 'file'}' exists and is not a folder" in capsys.readouterr().err
    monkeypatch.setenv(variable, "")
    with pytest.raises(SystemExit):
        reproduce.main(["reproduce", "--only", "notebook01"])
    assert f"${variable} is set but empty" in capsys.readouterr().err


def test_only_a_full_profile_reproduce_writes_the_committed_figures(tmp_path, monkeypatch):
    from latentpi_lite import config
    from latentpi_lite.context import RunContext

    monkeypatch.delenv(config.FIGURES_ENV_VAR, raising=False)
    monkeypatch.setattr(config, "REPO_ROOT", tmp_path)
    monkeypatch.setattr(config, "COMMITTED_FIGURES_DIR", tmp_path / "figures")
    assert RunContext.from_environment("quick").figures_dir == tmp_path / "figures" / "quick"
    assert RunContext.from_environment("full").figures_dir == tmp_path / "figures" / "full"   # notebooks, library calls
    args = reproduce.build_parser().parse_args(["reproduce"])
    ctx = reproduce._prepare_outputs(args, reproduce.build_parser(), "full")
    assert ctx.figures_dir == tmp_path / "figures"                     # reproduce --profile full


def test_a_failed_stage_is_reported_and_the_later_stages_still_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path))
    written = tmp_path / "after.txt"

    def broken(ctx):
        raise RuntimeError("the simulator fell over")

    def after(ctx):
        written.write_text(ctx.profile)
        return StageOutput([written])

    monkeypatch.setattr(reproduce, "stage_functions", lambda: {"broken": broken, "after": after})
    assert reproduce.main(["reproduce", "--profile", "quick"]) == 1
    out = capsys.readouterr().out
    assert written.read_text() == "quick"                              # the profile, passed in the context
    assert "FAILED (broken): RuntimeError: the simulator fell over" in out
    assert "FAILED stages: broken" in out
    run = json.loads((tmp_path / "reproduce_run.provenance.json").read_text())
    assert run["stages"]["broken"]["status"] == "failed" and run["stages"]["after"]["status"] == "ok"


def test_without_a_browser_the_ur5_pages_are_written_and_the_stills_skipped_with_one_warning(
        tmp_path, monkeypatch, capsys):
    from latentpi_lite.tasks.ur5 import browser as ur5_browser

    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path))
    monkeypatch.delenv("LATENTPI_CHROMIUM", raising=False)
    monkeypatch.setattr(ur5_browser, "CHROMIUM_CANDIDATES", ("no-such-browser-for-latentpi",))
    assert reproduce.main(["reproduce", "--profile", "quick", "--only", "ur5"]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "06_ur5_a.html").is_file() and not (tmp_path / "06_ur5_a.png").exists()
    warnings = [line for line in out.splitlines() if "no Chromium" in line]
    assert len(warnings) == 1, warnings                               # one line, in the summary
    assert warnings[0].startswith("warning (ur5): no Chromium") and "apt-get install" in warnings[0]
    run = json.loads((tmp_path / "reproduce_run.provenance.json").read_text())
    assert run["stages"]["ur5"]["status"] == "warning" and run["stages"]["ur5"]["files"] == ["06_ur5_a.html"]


def test_a_second_run_reads_everything_from_the_cache_and_keeps_other_stage_records(tmp_path, monkeypatch,
                                                                                   capsys):
    """--results points the cache elsewhere; the summary says computed vs cached per stage."""
    from latentpi_lite import config

    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path / "figures"))
    monkeypatch.delenv(config.RESULTS_ENV_VAR, raising=False)
    results = tmp_path / "cache"
    argv = ["reproduce", "--profile", "quick", "--only", "fig2", "--results", str(results)]
    assert reproduce.main(argv) == 0
    first = json.loads((tmp_path / "figures" / "reproduce_run.provenance.json").read_text())
    assert first["stages"]["fig2"]["jobs_computed"] > 0 and first["stages"]["fig2"]["jobs_cached"] == 0
    assert any(results.glob("fig2_letters/*.json")), "the jobs were cached under --results"
    capsys.readouterr()
    assert reproduce.main(argv) == 0
    out = capsys.readouterr().out
    second = json.loads((tmp_path / "figures" / "reproduce_run.provenance.json").read_text())
    assert second["stages"]["fig2"]["jobs_computed"] == 0
    assert second["stages"]["fig2"]["jobs_cached"] == first["stages"]["fig2"]["jobs_computed"]
    assert "fig2" in out and "computed" in out and "cached" in out
    assert reproduce.main(["reproduce", "--profile", "quick", "--only", "notebook01"]) == 0
    third = json.loads((tmp_path / "figures" / "reproduce_run.provenance.json").read_text())
    assert set(third["stages"]) == {"notebook01", "fig2"}            # fig2's record is kept
    assert third["stages"]["fig2"] == second["stages"]["fig2"] and third["stages_run"] == ["notebook01"]


def test_a_first_format_run_record_keeps_its_stage_times(tmp_path):
    old = {"command": "python -m latentpi_lite reproduce --profile full", "date_utc": "2026-12-13T17:02:54+00:00",
           "git": {"commit": "eb76381", "dirty": False}, "profile": "full",
           "stage_wall_time_s": {"table_1a": 1659.5, "table_1b": 1156.5}}
    (tmp_path / "reproduce_run.provenance.json").write_text(json.dumps(old))
    stages = reproduce.read_run_provenance(tmp_path)["stages"]
    assert stages["table_1a"]["wall_time_s"] == 1659.5 and stages["table_1b"]["git_commit"] == "eb76381"
    assert stages["table_1a"]["jobs_computed"] is None and stages["table_1a"]["profile"] == "full"
    (tmp_path / "reproduce_run.provenance.json").write_text("{not json")
    assert reproduce.read_run_provenance(tmp_path) == {}


def test_the_notebook_stages_run_in_notebook_order():
    from latentpi_lite.experiments.teaching import notebook02 as notebook02
    from latentpi_lite.experiments.teaching import notebook03 as notebook03

    stages = reproduce.stage_functions()
    names = list(stages)
    assert names[:3] == ["notebook01", "notebook02", "notebook03"]
    assert stages["notebook02"] is notebook02.notebook02_figures
    assert stages["notebook03"] is notebook03.notebook03_figures


def test_notebook03_draws_the_cached_demonstrations_with_their_hash(tmp_path, monkeypatch):
    """The stage reads the profile's cached training file (nothing is simulated when it is there)
    and names it, with its content hash, in each figure's provenance."""
    import numpy as np

    from latentpi_lite import config
    from latentpi_lite.experiments.fetchpush import job as fetchpush_job
    from latentpi_lite.experiments.fetchpush import settings as fs
    from latentpi_lite.experiments.teaching import notebook03 as notebook03
    from latentpi_lite.tasks.fetchpush import (
        demonstrations as fetchpush_demos, env as fetchpush_env, expert as fetchpush_expert
    )

    from latentpi_lite.context import RunContext

    ctx = RunContext("quick", tmp_path / "figures", tmp_path / "results", command="pytest")
    settings = fs.sweep_settings("quick")
    rng = np.random.default_rng(0)
    for split, n_episodes in (("train", settings.data.n_train_demos), ("validation", settings.data.n_validation_demos)):
        n_steps = n_episodes * fetchpush_env.EPISODE_STEPS
        demos = fetchpush_demos.Demonstrations(
            observations=rng.normal(scale=0.1, size=(n_steps, fetchpush_env.OBS_DIM)).astype(np.float32),
            actions=rng.uniform(-1, 1, size=(n_steps, fetchpush_env.ACTION_DIM)).astype(np.float32),
            episode_ids=np.repeat(np.arange(n_episodes), fetchpush_env.EPISODE_STEPS),
            episode_starts=np.arange(n_episodes + 1) * fetchpush_env.EPISODE_STEPS,
            seeds=np.arange(n_episodes, dtype=np.int64),
            expert_settings=np.zeros((n_episodes, len(fetchpush_expert.ExpertSettings.names()))))
        fetchpush_demos.save_demonstrations(demos, fetchpush_job.demonstrations_path(split, n_episodes, ctx.results_dir))
    train_path = fetchpush_job.demonstrations_path("train", settings.data.n_train_demos, ctx.results_dir)
    monkeypatch.setattr(fetchpush_demos, "collect_demonstrations", lambda *args, **kwargs: pytest.fail("collected"))

    written = notebook03.notebook03_figures(ctx).files
    assert [path.name for path in written] == list(notebook03.FIGURES)
    for path in written:
        record = json.loads(path.with_name(path.name + ".provenance.json").read_text())
        assert record["command"] == "pytest" and record["n_plotted"] == notebook03.N_PLOTTED
        assert record["demonstrations"] == {"file": str(train_path.resolve()),
                                            "sha256": fetchpush_job.demonstration_hash(train_path)}
