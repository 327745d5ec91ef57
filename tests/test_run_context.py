"""The run context (:mod:`latentpi_lite.context`): built once from explicit arguments and the
environment, and the package's one reader of the environment.

The AST scan below fails on any ``os.environ`` / ``os.getenv`` / ``environ.get`` use or
``contextvars.ContextVar`` in ``latentpi_lite/`` outside :meth:`RunContext.from_environment`
(the profile and folders, and where this machine keeps the letter data, its cache and Chromium).
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from latentpi_lite import config, context, provenance
from latentpi_lite.context import RunContext

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "latentpi_lite"

#: The one function that reads the environment.
READER = ("context.py", "RunContext.from_environment")


class _Finder(ast.NodeVisitor):
    def __init__(self) -> None:
        self.scope: list[str] = []
        self.found: list[tuple[str, int, str]] = []

    def _enter(self, node) -> None:
        self.scope.append(node.name)
        self.generic_visit(node)
        self.scope.pop()

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _enter

    def _hit(self, node, what: str) -> None:
        self.found.append((".".join(self.scope) or "<module>", node.lineno, what))

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if node.attr in ("environ", "getenv", "ContextVar") and isinstance(node.value, ast.Name) \
                and node.value.id in ("os", "contextvars"):
            self._hit(node, f"{node.value.id}.{node.attr}")
        elif node.attr == "get" and isinstance(node.value, ast.Name) and node.value.id == "environ":
            self._hit(node, "environ.get")
        self.generic_visit(node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.module in ("os", "contextvars"):
            for alias in node.names:
                if alias.name in ("environ", "getenv", "ContextVar"):
                    self._hit(node, f"from {node.module} import {alias.name}")
        self.generic_visit(node)


def _uses() -> dict[tuple[str, str], list[str]]:
    uses: dict[tuple[str, str], list[str]] = {}
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        finder = _Finder()
        finder.visit(ast.parse(path.read_text(), filename=str(path)))
        for scope, line, what in finder.found:
            uses.setdefault((path.relative_to(PACKAGE_DIR).as_posix(), scope), []).append(f"line {line}: {what}")
    return uses


def test_the_finder_sees_every_form():
    finder = _Finder()
    finder.visit(ast.parse("import os, contextvars\nfrom os import environ\n"
                           "def f():\n    return os.environ['A'], os.getenv('B'), environ.get('C')\n"
                           "V = contextvars.ContextVar('v')\n"))
    assert [what for _, _, what in finder.found] == ["from os import environ", "os.environ", "os.getenv",
                                                     "environ.get", "contextvars.ContextVar"]
    assert {scope for scope, _, _ in finder.found} == {"<module>", "f"}


def test_the_environment_is_read_in_one_function_only():
    uses = _uses()
    assert READER in uses
    unexpected = {place: lines for place, lines in uses.items() if place != READER}
    assert not unexpected, ("run state read from the environment or a contextvar outside "
                            f"RunContext.from_environment (pass it down instead): {unexpected}")


def test_config_reads_no_environment():
    assert not any(path == "config.py" for path, _ in _uses())
    for name in ("profile_name", "is_quick", "figures_dir", "results_dir", "set_profile", "profile_scope"):
        assert not hasattr(config, name), name


# ------------------------------------------------------------------ the constructor


def test_explicit_arguments_win_over_the_environment(tmp_path):
    environ = {config.PROFILE_ENV_VAR: "paper", config.FIGURES_ENV_VAR: str(tmp_path / "env_figures"),
               config.RESULTS_ENV_VAR: str(tmp_path / "env_results")}
    from_env = RunContext.from_environment(environ=environ)
    assert (from_env.profile, from_env.figures_dir, from_env.results_dir) == \
        ("paper", tmp_path / "env_figures", tmp_path / "env_results")
    explicit = RunContext.from_environment("full", tmp_path / "f", tmp_path / "r", command="c", n_jobs=2,
                                           backend="threading", environ=environ)
    assert explicit == RunContext("full", tmp_path / "f", tmp_path / "r", "c", 2, "threading", None)
    assert explicit.figures_dir.is_dir() and explicit.results_dir.is_dir() and not explicit.is_quick


def test_the_defaults_are_per_profile_folders_and_quick(tmp_path, monkeypatch):
    monkeypatch.setattr(config, "REPO_ROOT", tmp_path)
    ctx = RunContext.from_environment(environ={})
    assert ctx == RunContext("quick", tmp_path / "figures" / "quick", tmp_path / "results" / "quick")
    assert RunContext.from_environment(environ={config.QUICK_ENV_VAR: "0"}).profile == "full"
    committed = RunContext.from_environment("full", default_figures_dir=tmp_path / "figures", environ={})
    assert committed.figures_dir == tmp_path / "figures"


@pytest.mark.parametrize("environ, message", [
    ({config.PROFILE_ENV_VAR: "medium"}, "LATENTPI_PROFILE='medium'"),
    ({config.QUICK_ENV_VAR: "maybe"}, "LATENTPI_QUICK='maybe'"),
    ({config.FIGURES_ENV_VAR: " "}, r"\$LATENTPI_FIGURES_DIR is set but empty"),
])
def test_a_bad_environment_is_named(environ, message):
    with pytest.raises(ValueError, match=message):
        RunContext.from_environment(environ=environ)


def test_a_bad_value_is_refused(tmp_path):
    with pytest.raises(ValueError, match="profile 'medium'"):
        RunContext("medium", tmp_path, tmp_path)
    with pytest.raises(ValueError, match="n_jobs"):
        RunContext("quick", tmp_path, tmp_path, n_jobs=0)


def test_the_context_is_a_frozen_value(tmp_path):
    ctx = RunContext("quick", str(tmp_path), tmp_path)
    assert isinstance(ctx.figures_dir, Path) and hash(ctx) == hash(RunContext("quick", tmp_path, tmp_path))
    with pytest.raises(AttributeError):
        ctx.profile = "full"
    assert ctx.replace(n_jobs=2).n_jobs == 2 and ctx.n_jobs == 1


# ------------------------------------------------------------------ writing where the context says


def test_two_contexts_write_two_folders(tmp_path):
    import matplotlib.pyplot as plt

    written = []
    for name in ("a", "b"):
        ctx = RunContext.from_environment("quick", tmp_path / name / "figures", tmp_path / name / "results",
                                          environ={})
        fig, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        written.append(provenance.save_figure(fig, "00_test.png", command="pytest", figures_dir=ctx.figures_dir,
                                              profile=ctx.profile))
        plt.close(fig)
    assert written == [tmp_path / "a" / "figures" / "00_test.png", tmp_path / "b" / "figures" / "00_test.png"]
    assert all(provenance.provenance_path(path).is_file() for path in written)


def test_a_notebook_style_context_reaches_the_reproduce_run_record(tmp_path, monkeypatch):
    """A notebook's first cell builds the context once; the run record goes where it says."""
    from latentpi_lite.pipeline import reproduce

    ctx = RunContext.from_environment("quick", tmp_path / "figures", tmp_path / "results", command="notebook",
                                      environ={})
    path = reproduce._write_run_provenance(ctx, 1.0, {})
    assert path == tmp_path / "figures" / reproduce.RUN_PROVENANCE
    record = reproduce.read_run_provenance(ctx.figures_dir)
    assert record["command"] == "notebook" and record["profile"] == "quick"


def test_reproduce_builds_its_context_from_the_options(tmp_path, monkeypatch):
    from latentpi_lite.pipeline import reproduce

    monkeypatch.setenv(config.FIGURES_ENV_VAR, str(tmp_path / "figures"))
    parser = reproduce.build_parser()
    args = parser.parse_args(["reproduce", "--results", str(tmp_path / "cache"), "--jobs", "2"])
    ctx = reproduce._prepare_outputs(args, parser, "quick", "the command")
    assert ctx == RunContext("quick", tmp_path / "figures", tmp_path / "cache", "the command", 2, "loky", None)


def test_nothing_ambient_is_left():
    for name in ("ambient", "profile_name", "is_quick", "figures_dir", "results_dir", "export_environment",
                 "set_profile", "profile_scope"):
        assert not hasattr(context, name), name
    from latentpi_lite.runner import backends, sweep

    for name in ("sweep_options", "ACTIVE_OPTIONS", "ACTIVE_LOGS", "SweepOptions"):
        assert not hasattr(backends, name) and not hasattr(sweep, name), name


def test_every_stage_takes_the_context_alone():
    import inspect

    from latentpi_lite.pipeline import reproduce

    for name, stage in reproduce.stage_functions().items():
        if stage is None:                                   # the report: run by reproduce itself
            continue
        parameters = list(inspect.signature(stage).parameters.values())
        assert parameters[0].name == "ctx", name
        assert all(p.default is not inspect.Parameter.empty for p in parameters[1:]), name


def test_the_context_gives_the_sweeps_their_options_and_log(tmp_path):
    from latentpi_lite.runner import sweep
    from latentpi_lite.runner.jobs import Job

    ctx = RunContext("quick", tmp_path / "f", tmp_path / "r", n_jobs=1, backend="threading", job_log=[])
    assert ctx.sweep_args() == {"results_dir": tmp_path / "r", "n_jobs": 1, "backend": "threading",
                                "scheduler_address": None, "log": ctx.job_log}
    assert ctx.sweep_args(n_jobs=2)["n_jobs"] == 2
    jobs = [Job(experiment="ctx_test", task="t", method="m", n_skills=None, data_fraction=1.0, seed=seed,
                      profile="quick") for seed in (0, 1)]
    results = sweep.run_jobs(jobs, _square, progress=False, **ctx.sweep_args())
    assert [r["result"]["value"] for r in results] == [0, 1] and ctx.job_log == [results]
    assert (tmp_path / "r" / "ctx_test").is_dir()
    assert ctx == ctx.replace(job_log=[]) and ctx.replace(job_log=None).job_log is None   # the log is not the value
    with pytest.raises(ValueError, match="job_log"):
        ctx.replace(job_log=())


def _square(job) -> dict:
    return {"value": job.seed ** 2}


def test_the_context_writes_with_its_command_and_profile(tmp_path):
    ctx = RunContext("full", tmp_path / "f", tmp_path / "r", command="the command")
    path = ctx.write_text("x.md", "hello\n", wall_time_s=2.0, extra_field=3)
    assert path == tmp_path / "f" / "x.md" and path.read_text() == "hello\n"
    record = json.loads(provenance.provenance_path(path).read_text())
    assert (record["command"], record["profile"], record["wall_time_s"], record["extra_field"]) == \
        ("the command", "full", 2.0, 3)
    with pytest.raises(ValueError, match="bare file name"):
        ctx.write_text("../x.md", "")
