"""The paper's file fills our tables but cannot shape them, and is read only when its values are needed.

Our Tables Ia-IIb take their rows from the method registry and their columns from the tables'
definition (:func:`latentpi_lite.experiments.fetchpush.layout.table_shape`); the paper's file
must hold exactly those rows and columns and exactly the pinned bytes, or reading it raises a
``ValueError`` naming the file. Every copy here lives in ``tmp_path``; the package's file is only read.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from latentpi_lite import config
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments import methods, paper

REPO = Path(__file__).resolve().parents[1]


def _original() -> dict:
    return json.loads(paper.PAPER_TABLES_PATH.read_text())


def _write(tmp_path: Path, data: dict | str, name: str = "paper_tables.json") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data, indent=2))
    return path


def _raises_naming(path: Path, *patterns: str, call=None):
    """The ValueError of reading ``path`` (``call``, default every table's values), checked to name
    the path and to match each of ``patterns``."""
    call = call or (lambda: [paper.table_values(table, path) for table in paper.TABLE_ENTRIES])
    with pytest.raises(ValueError) as caught:
        call()
    message = str(caught.value)
    assert str(path.resolve()) in message, message
    for pattern in patterns:
        assert re.search(pattern, message), (pattern, message)
    return message


def _truncated(tmp_path: Path) -> Path:
    return _write(tmp_path, paper.PAPER_TABLES_PATH.read_text()[:400], "truncated.json")


# ------------------------------------------------------------------ the shipped file


def test_the_shipped_file_is_the_pinned_one_and_fits_our_tables():
    assert hashlib.sha256(paper.PAPER_TABLES_PATH.read_bytes()).hexdigest() == paper.PAPER_TABLES_SHA256
    for table in layout.TABLES:
        rows, columns = layout.table_shape(table)
        values = paper.table_values(table)
        assert list(values) == list(rows)
        assert all(list(cells) == list(columns) for cells in values.values())
    assert len(paper.claims()) == paper.N_CLAIMS


# ------------------------------------------------------------------ a copy that is not our tables' shape


def test_a_deleted_row_names_the_file_the_entry_and_the_row(tmp_path):
    data = _original()
    del data["table_1a_success_vs_skills"]["rows"]["Latent PI controllers"]
    _raises_naming(_write(tmp_path, data), "table_1a_success_vs_skills", r"missing row 'Latent PI controllers'")


def test_a_deleted_column_names_the_file_the_entry_and_the_column(tmp_path):
    data = _original()
    spec = data["table_2a_robustness_auc_vs_skills"]
    index = spec["columns"].index(20)
    del spec["columns"][index]
    for cells in spec["rows"].values():
        del cells[index]
    _raises_naming(_write(tmp_path, data), "table_2a_robustness_auc_vs_skills", r"missing column 20\b")


def test_an_extra_row_names_the_file_the_entry_and_the_row(tmp_path):
    data = _original()
    data["table_1b_success_vs_data_fraction"]["rows"]["Transformer (20)"] = [[50.0, 1.0]] * 4
    _raises_naming(_write(tmp_path, data), "table_1b_success_vs_data_fraction", r"extra row 'Transformer \(20\)'")


def test_an_extra_column_names_the_file_the_entry_and_the_column(tmp_path):
    data = _original()
    spec = data["table_2b_robustness_auc_vs_data_fraction"]
    spec["columns"].append(0.1)
    for cells in spec["rows"].values():
        cells.append([10.0, 1.0])
    _raises_naming(_write(tmp_path, data), "table_2b_robustness_auc_vs_data_fraction", r"extra column 0\.1\b")


def test_a_truncated_file_names_the_file(tmp_path):
    path = _truncated(tmp_path)
    _raises_naming(path, "cannot read the paper's tables")
    _raises_naming(path, "cannot read the paper's tables", call=lambda: paper.claims(path))


def test_a_changed_value_is_a_hash_mismatch_naming_both_hashes(tmp_path):
    data = _original()
    data["table_1a_success_vs_skills"]["rows"]["Latent PI controllers"][2] = [87.3, 1.02]   # in range, same shape
    path = _write(tmp_path, data)
    found = hashlib.sha256(path.read_bytes()).hexdigest()
    _raises_naming(path, "sha256", paper.PAPER_TABLES_SHA256, found)
    # the same bytes as the shipped file, at another path, are accepted
    same = tmp_path / "copy.json"
    same.write_bytes(paper.PAPER_TABLES_PATH.read_bytes())
    assert paper.table_values("table_1a", same) == paper.table_values("table_1a")


def test_a_file_edited_in_place_is_read_again(tmp_path):
    path = tmp_path / "paper_tables.json"
    path.write_bytes(paper.PAPER_TABLES_PATH.read_bytes())
    assert paper.claims(path) == paper.claims()
    path.write_text(paper.PAPER_TABLES_PATH.read_text()[:400])
    _raises_naming(path, "cannot read", call=lambda: paper.claims(path))


# ------------------------------------------------------------------ the rows are the registry's


def test_our_rows_are_the_registrys_methods_and_the_columns_the_tables():
    skilled = [(m.paper_row, m.name) for m in methods.METHODS.values() if m.has_skills]
    every = [(m.paper_row, m.name) for m in methods.METHODS.values()]
    by_fraction = [(m.paper_row + (f" ({m.reported_n_skills})" if m.has_skills else ""), m.name)
                   for m in methods.METHODS.values()]
    assert layout.table_rows("table_1a") == skilled
    assert layout.table_rows("table_2a") == every
    assert layout.table_rows("table_1b") == layout.table_rows("table_2b") == by_fraction
    assert layout.table_columns("table_1a") == layout.table_columns("table_2a") == layout.SKILL_COUNTS
    assert layout.table_columns("table_1b") == layout.table_columns("table_2b") == layout.DATA_FRACTIONS
    for table in layout.TABLES:
        cells = ef.table_cells(table)
        assert list(dict.fromkeys((cell.row, cell.method) for cell in cells)) == layout.table_rows(table)
        assert list(dict.fromkeys(cell.column for cell in cells)) == list(layout.table_columns(table))


def test_the_cells_do_not_read_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(paper, "PAPER_TABLES_PATH", _truncated(tmp_path))
    assert [cell.method for cell in ef.table_cells("table_1a")][::4] == ["mdn", "latent_p", "latent_pi"]
    with pytest.raises(ValueError, match="truncated.json: cannot read"):
        ef.PAPER_VALUES["table_1a"]


def test_a_method_added_to_the_registry_is_a_row_the_file_must_hold(monkeypatch):
    extra = methods.Method("latent_pid", "pi", "latent PID", "Latent PID controllers", 20, ())
    monkeypatch.setitem(methods.METHODS, extra.name, extra)
    assert ("Latent PID controllers", "latent_pid") in layout.table_rows("table_1a")
    assert ("Latent PID controllers (20)", "latent_pid") in layout.table_rows("table_2b")
    _raises_naming(paper.PAPER_TABLES_PATH, "table_1a_success_vs_skills", r"missing row 'Latent PID controllers'")


def test_a_method_dropped_from_the_registry_leaves_an_extra_row(monkeypatch):
    monkeypatch.delitem(methods.METHODS, "latent_pi")
    assert all(method != "latent_pi" for _, method in layout.table_rows("table_1a"))
    _raises_naming(paper.PAPER_TABLES_PATH, "table_1a_success_vs_skills", r"extra row 'Latent PI controllers'")


def test_the_files_order_does_not_order_our_rows_or_columns(tmp_path, monkeypatch):
    data = _original()
    spec = data["table_1b_success_vs_data_fraction"]
    spec["rows"] = dict(reversed(list(spec["rows"].items())))
    spec["columns"].reverse()
    for cells in spec["rows"].values():
        cells.reverse()
    path = _write(tmp_path, data)
    shipped = paper.table_values("table_1b")
    monkeypatch.setattr(paper, "PAPER_TABLES_SHA256", hashlib.sha256(path.read_bytes()).hexdigest())
    reordered = paper.table_values("table_1b", path)
    assert reordered == shipped
    assert list(reordered) == layout.table_rows("table_1b")
    assert all(list(cells) == list(layout.DATA_FRACTIONS) for cells in reordered.values())


# ------------------------------------------------------------------ nothing reads it at import


def _run(args: list[str], env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=env["LATENTPI_TEST_COPY"], env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def truncated_env(tmp_path) -> dict[str, str]:
    """The environment of a process that imports a copy of the package (under ``tmp_path/copy``,
    first on its path) whose paper file is truncated, and writes under ``tmp_path``."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(REPO / "latentpi_lite", copy / "latentpi_lite",
                    ignore=shutil.ignore_patterns("__pycache__"))
    truncated = copy / "latentpi_lite" / "data" / paper.PAPER_TABLES_PATH.name
    truncated.write_text(paper.PAPER_TABLES_PATH.read_text()[:400])
    env = dict(os.environ)
    env["LATENTPI_TEST_COPY"] = str(copy)
    env["PYTHONPATH"] = os.pathsep.join([str(copy), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env[config.FIGURES_ENV_VAR] = str(tmp_path / "figures")
    env[config.RESULTS_ENV_VAR] = str(tmp_path / "results")
    env[config.QUICK_ENV_VAR] = "1"
    env.pop(config.PROFILE_ENV_VAR, None)
    return env


def test_help_and_every_import_work_with_a_truncated_file(truncated_env):
    help_run = _run(["-m", "latentpi_lite", "--help"], truncated_env, 300)
    assert help_run.returncode == 0, help_run.stderr
    assert "reproduce" in help_run.stdout
    code = ("import importlib, pkgutil, latentpi_lite\n"
            "names = [m.name for m in pkgutil.walk_packages(latentpi_lite.__path__, 'latentpi_lite.')]\n"
            "for name in names:\n"
            "    importlib.import_module(name)\n"
            "from latentpi_lite.experiments import paper\n"
            "try:\n"
            "    paper.claims()\n"
            "except ValueError as error:\n"
            "    print('refused:', error)\n"
            "print(len(names), 'modules imported')\n")
    imports = _run(["-c", code], truncated_env, 600)
    assert imports.returncode == 0, imports.stderr
    assert "modules imported" in imports.stdout
    truncated = Path(truncated_env["LATENTPI_TEST_COPY"]) / "latentpi_lite" / "data" / paper.PAPER_TABLES_PATH.name
    assert f"refused: {truncated.resolve()}: cannot read" in imports.stdout


def test_a_stage_that_needs_no_paper_values_runs_with_a_truncated_file(truncated_env):
    run = _run(["-m", "latentpi_lite", "reproduce", "--only", "notebook01"], truncated_env, 600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "notebook01  ok" in run.stdout
