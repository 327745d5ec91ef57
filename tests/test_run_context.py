"""The run context (:mod:`latentpi_lite.context`): built once from explicit arguments and the
environment, and the package's one reader of the environment.

The AST scan below fails on any ``os.environ`` / ``os.getenv`` / ``environ.get`` use or
``contextvars.ContextVar`` in ``latentpi_lite/`` outside :meth:`RunContext.from_environment`,
except the entries of :data:`NOT_YET_PASSED`: the run state that is still ambient (issue 23,
item 3, what is left). That list may only shrink: an entry that no longer occurs fails too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from latentpi_lite import config, context, provenance
from latentpi_lite.context import RunContext

PACKAGE_DIR = Path(__file__).resolve().parents[1] / "latentpi_lite"

#: The one function that reads the environment.
READER = ("context.py", "RunContext.from_environment")
#: What still reads or writes the environment, or carries run state in a contextvar, and is to be
#: replaced by a value passed down (``docs/decisions.md``, "Run context (issue 23)").
NOT_YET_PASSED = {
    # reproduce exports the context it built for the stages' ambient writers and the workers
    ("context.py", "export_environment"),
    ("context.py", "profile_scope"),
    # n_jobs / backend / scheduler address and the per-stage job log of reproduce
    ("runner/backends.py", "<module>"),
    # package variables that are not run state yet: the letters data file and cache, Chromium
    ("tasks/letters/files.py", "default_cache_dir"),
    ("tasks/letters/files.py", "find_letters_file"),
    ("tasks/ur5/browser.py", "find_chromium"),
}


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
    unexpected = {place: lines for place, lines in uses.items() if place != READER and place not in NOT_YET_PASSED}
    assert not unexpected, ("run state read from the environment or a contextvar outside "
                            f"RunContext.from_environment (pass it down instead): {unexpected}")
    stale = NOT_YET_PASSED - set(uses)
    assert not stale, f"no longer ambient: remove from NOT_YET_PASSED: {sorted(stale)}"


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


def test_the_ambient_accessors_follow_the_exported_context(tmp_path, monkeypatch):
    for variable in (config.QUICK_ENV_VAR, config.PROFILE_ENV_VAR, config.FIGURES_ENV_VAR, config.RESULTS_ENV_VAR):
        monkeypatch.setenv(variable, "")          # restored (or removed) at teardown
        monkeypatch.delenv(variable)
    ctx = RunContext.from_environment("paper", tmp_path / "f", tmp_path / "r", environ={})
    context.export_environment(ctx)
    assert context.ambient() == RunContext("paper", (tmp_path / "f").resolve(), (tmp_path / "r").resolve())
