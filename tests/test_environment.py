"""The environment is the one environment.txt pins, and notebooks are committed stripped."""

import json
import re
from importlib import metadata
from pathlib import Path

import pytest

from latentpi_lite import config

from latentpi_lite.context import RunContext

FETCH_MUJOCO_MAX = (3, 12)  # gymnasium-robotics 1.4.2's Fetch envs fail from mujoco 3.12 on


def _version_tuple(version: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", version)[:3])


def check_mujoco_compatible(mujoco_version: str) -> None:
    """Raise with the fix when the installed mujoco breaks gymnasium-robotics' Fetch envs."""
    if _version_tuple(mujoco_version)[:2] >= FETCH_MUJOCO_MAX:
        raise RuntimeError(
            f"mujoco {mujoco_version} is installed, but gymnasium-robotics 1.4.2's Fetch envs fail on "
            f"mujoco >= 3.12 (set_joint_qpos tests joint-type enums with `in`). Fix: "
            f"`pip install mujoco==3.11.0` (the pin in environment.txt), or rebuild the venv: "
            f"`rm -rf .venv && make test`."
        )


def test_mujoco_check_rejects_incompatible_versions():
    for bad in ("3.12.0", "3.13.1", "4.0.0"):
        with pytest.raises(RuntimeError, match="pip install mujoco==3.11.0"):
            check_mujoco_compatible(bad)
    check_mujoco_compatible("3.11.0")


def test_installed_mujoco_is_compatible_with_fetch_envs():
    check_mujoco_compatible(metadata.version("mujoco"))


def test_installed_versions_match_the_lock():
    lock = {}
    for line in (config.REPO_ROOT / "environment.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==")
            lock[name.lower().replace("_", "-")] = version
    for name in ("torch", "mujoco", "gymnasium-robotics", "control", "numpy", "nbval", "meshcat"):
        installed = metadata.version(name).split("+")[0]  # torch's local label: 2.13.0+cpu
        assert installed == lock[name], f"{name}: installed {installed}, environment.txt pins {lock[name]}"


def test_quick_mode_is_on_in_tests():
    assert RunContext.from_environment().is_quick, "conftest.py must set LATENTPI_QUICK=1 so nbval kernels inherit it"


@pytest.mark.parametrize("notebook", sorted((config.REPO_ROOT / "notebooks").glob("*.ipynb")),
                         ids=lambda p: p.name)
def test_notebooks_are_committed_without_outputs(notebook: Path):
    cells = json.loads(notebook.read_text())["cells"]
    dirty = [i for i, c in enumerate(cells) if c["cell_type"] == "code"
             and (c.get("outputs") or c.get("execution_count") is not None)]
    assert not dirty, (f"{notebook.name}: code cells {dirty} carry outputs; strip them with "
                       f"`jupyter nbconvert --clear-output --inplace {notebook}`")


def test_notebooks_are_ordered_and_named():
    names = [p.name for p in sorted((config.REPO_ROOT / "notebooks").glob("*.ipynb"))]
    assert names, "no notebooks found"
    for name in names:
        assert re.fullmatch(r"\d\d_[a-z0-9_]+\.ipynb", name), f"notebook name {name!r} is not NN_snake_case.ipynb"
