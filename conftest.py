"""Test setup shared by the unit tests and nbval.

Set before anything imports the package, and inherited by the nbval kernels (child processes):
quick profile, headless matplotlib, figures and results written to throwaway folders so tests
never touch the committed full-profile results. Those folders, ``latentpi_test_<session>_*`` in
the system temp directory, are removed when the session ends; the session fails if its tests
left any other folder of that name there (the pytest runs that tests start inherit the session
token, so their leftovers count too, and other processes' folders never do).
"""

import os
import secrets
import shutil
import tempfile

import pytest

TEMP_PREFIX = "latentpi_test_"
SESSION_ENV_VAR = "LATENTPI_TEST_SESSION"
SESSION_PREFIX = f"{TEMP_PREFIX}{os.environ.setdefault(SESSION_ENV_VAR, secrets.token_hex(4))}_"
"""Prefix of the temp folders of this session and of the pytest runs its tests start."""

_TEMP_BEFORE = {name for name in os.listdir(tempfile.gettempdir()) if name.startswith(TEMP_PREFIX)}
_CREATED: list[str] = []


def _session_temp_dir(kind: str) -> str:
    """A new ``<temp>/latentpi_test_<session>_<kind>_*`` folder, removed when the session ends."""
    path = tempfile.mkdtemp(prefix=f"{SESSION_PREFIX}{kind}_")
    _CREATED.append(path)
    return path


os.environ["LATENTPI_QUICK"] = "1"
os.environ.pop("LATENTPI_PROFILE", None)          # a shell's LATENTPI_PROFILE would override the quick profile
os.environ["MPLBACKEND"] = "Agg"
for _variable, _kind in (("LATENTPI_FIGURES_DIR", "figures"), ("LATENTPI_RESULTS_DIR", "results")):
    if _variable not in os.environ:
        os.environ[_variable] = _session_temp_dir(_kind)


@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session: pytest.Session) -> None:
    """Remove this session's temp folders; fail the session if tests left others of its name."""
    for path in _CREATED:
        shutil.rmtree(path, ignore_errors=True)
    temp = tempfile.gettempdir()
    left = sorted(name for name in os.listdir(temp) if name.startswith(SESSION_PREFIX) and name not in _TEMP_BEFORE)
    if not left:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    lines = [f"tests left {len(left)} temporary folder(s) in {temp}:", *left]
    if reporter is not None:
        reporter.write_sep("=", "temporary folders left behind", red=True)
        for line in lines:
            reporter.write_line(line, red=True)
    else:
        print("\n".join(lines))
    if session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
