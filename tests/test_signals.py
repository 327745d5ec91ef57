"""The suite passes however it is started, and cleans up after itself.

A background job of a non-interactive shell (CI's ``.ci/run`` runs ``make test`` so) starts with
SIGINT ignored, and so does every process it starts unless that process restores the handler:
the signal tests must pass there too. And no test may leave a ``latentpi_test_*`` folder in the
system temp directory (see ``conftest.py``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

IGNORING_SIGINT = "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); " \
                  "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"
"""``python -c IGNORING_SIGINT ARGS...`` runs ``python ARGS...`` with SIGINT ignored, as a background job."""

SIGNAL_TESTS = ["tests/test_interrupts.py", "tests/test_claims.py", "-k", "signal or sigterm"]
"""The tests that signal a run (a child process, or this one): this file's are not among them."""


def test_the_signal_tests_pass_when_pytest_starts_with_sigint_ignored():
    """pytest started as a background job would be (SIGINT ignored) runs the signal tests: all pass."""
    probe = subprocess.run([sys.executable, "-c", IGNORING_SIGINT, "-c",
                            "import signal; print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)"],
                           capture_output=True, text=True, timeout=120)
    assert probe.stdout.strip() == "True", probe.stdout + probe.stderr
    run = subprocess.run([sys.executable, "-c", IGNORING_SIGINT, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          *SIGNAL_TESTS], cwd=ROOT, capture_output=True, text=True, timeout=1200)
    summary = run.stdout.strip().splitlines()[-1] if run.stdout.strip() else ""
    assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-3000:]
    passed = re.search(r"(\d+) passed", summary)
    assert passed and int(passed.group(1)) >= 7 and "failed" not in summary and "error" not in summary, summary


LEAVES = textwrap.dedent("""
    import os, tempfile
    from pathlib import Path

    def test_records_the_session_folders_and_leaves_one(tmp_path):
        Path(os.environ["REPORT"]).write_text(os.environ["LATENTPI_FIGURES_DIR"] + "\\n"
                                              + os.environ["LATENTPI_RESULTS_DIR"])
        prefix = f"latentpi_test_{os.environ['LATENTPI_TEST_SESSION']}_"
        if os.environ["LEAVE"] == "own":
            tempfile.mkdtemp(prefix=prefix + "left_")              # a leak of this session
        else:
            tempfile.mkdtemp(prefix="latentpi_test_elsewhere_")    # as if another process made it
""")


@pytest.mark.parametrize("leave", ["own", "unrelated"])
def test_a_session_removes_its_temp_folders_and_fails_on_a_leftover(tmp_path, leave):
    """A pytest session with this conftest removes the figures and results folders it made; a
    folder of its own name left by a test fails the session, naming it; a new ``latentpi_test_*``
    folder of another name (another process's) does not."""
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copyfile(ROOT / "conftest.py", suite / "conftest.py")
    (suite / "test_leaves.py").write_text(LEAVES)
    token = f"check{os.getpid()}"
    report = tmp_path / "session_folders.txt"
    env = {name: value for name, value in os.environ.items()
           if name not in ("LATENTPI_FIGURES_DIR", "LATENTPI_RESULTS_DIR")}
    env.update(LATENTPI_TEST_SESSION=token, REPORT=str(report), LEAVE=leave)
    temp = Path(tempfile.gettempdir())
    before = set(os.listdir(temp))
    try:
        run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_leaves.py"],
                             cwd=suite, env=env, capture_output=True, text=True, timeout=300)
        made = report.read_text().split("\n")
        assert all(Path(folder).name.startswith(f"latentpi_test_{token}_") for folder in made), made
        assert not any(Path(folder).exists() for folder in made), made              # removed at the end
        if leave == "own":
            assert run.returncode == 1, run.stdout[-3000:]
            assert "temporary folders left behind" in run.stdout and f"latentpi_test_{token}_left_" in run.stdout
        else:
            assert run.returncode == 0, run.stdout[-3000:]
    finally:
        for name in set(os.listdir(temp)) - before:
            if name.startswith((f"latentpi_test_{token}_", "latentpi_test_elsewhere_")):
                shutil.rmtree(temp / name, ignore_errors=True)
