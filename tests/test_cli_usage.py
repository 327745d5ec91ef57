"""Usage errors come up front: a bad option or environment value stops ``reproduce`` before any stage
runs, with exit status 2 and one line that names what is wrong (argparse's convention)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from latentpi_lite.pipeline import reproduce

REPO = Path(__file__).resolve().parents[1]


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as stopped:
        reproduce.main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize("variable, value", [("LATENTPI_PROFILE", "bogus"), ("LATENTPI_QUICK", "maybe")])
def test_a_bad_environment_value_is_a_usage_error_naming_the_variable(variable, value, monkeypatch, capsys):
    monkeypatch.delenv("LATENTPI_PROFILE", raising=False)
    monkeypatch.setenv(variable, value)
    line = _usage_error(["reproduce", "--only", "notebook01"], capsys)
    assert variable in line and repr(value) in line


def test_a_backend_that_is_not_installed_is_refused_before_any_stage(monkeypatch, capsys, tmp_path):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *args: None if name == "ray" else real(name, *args))
    ran = []
    monkeypatch.setattr(reproduce, "_run_stage", lambda stage: ran.append(stage))
    line = _usage_error(["reproduce", "--backend", "ray", "--results", str(tmp_path)], capsys)
    assert "--backend ray" in line and "ray" in line and "pip install" in line
    assert not ran


@pytest.mark.parametrize("jobs", ["0", "-3", "100000"])
def test_jobs_out_of_range_is_a_usage_error(jobs, capsys, tmp_path):
    line = _usage_error(["reproduce", "--jobs", jobs, "--results", str(tmp_path)], capsys)
    assert "--jobs" in line


def test_the_jobs_cap_follows_the_cores_and_memory():
    cap = reproduce.max_local_jobs()
    assert 1 <= cap <= (os.cpu_count() or 1)


def test_a_bad_environment_value_exits_2_from_the_command_line_too(tmp_path):
    env = dict(os.environ, LATENTPI_PROFILE="bogus")
    done = subprocess.run([sys.executable, "-m", "latentpi_lite", "reproduce", "--only", "notebook01"], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr and "LATENTPI_PROFILE" in done.stderr
