"""The repository stands alone: no tracked file points outside it, and no stray files sit at its top.

A user's clone has nothing beside it, so a tracked file that names the workspace's shared folder
beside the checkout, an absolute path on some machine (under ``/work``, ``/home``, ``/usr``...) or
reaches above the repository root works only on the machine it was written on.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from latentpi_lite import config

#: What points outside the repository: the sibling ``shared`` folder, an absolute path under a
#: machine's top-level folders, or a path built above the repository root.
OUTSIDE = re.compile(
    r"\.\./shared"
    r"|(?<![\w.~:$-])/(?:work|root|home|tmp|mnt|opt|usr|srv|var|shared|scratch|data|Users)/"
    r"|REPO_ROOT\.parent")
SHEBANG = re.compile(r"^#!/usr/bin/env \w+$")

#: The top level the project keeps (the layout the user asked for, plus the usual project files).
TOP_LEVEL = {"README.md", "environment.txt", "pyproject.toml", "Makefile", "conftest.py", ".gitignore",
             ".ci", "benchmarks", "docs", "figures", "latentpi_lite", "notebooks", "scripts", "tests",
             "results"}       # results/: the long profiles' small JSON job records (see .gitignore)


def tracked_files() -> list[Path]:
    try:
        listed = subprocess.run(["git", "ls-files", "-z"], cwd=config.REPO_ROOT, check=True,
                                capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        pytest.fail(f"`git ls-files` failed in {config.REPO_ROOT} ({error}); the test needs a git checkout")
    return [config.REPO_ROOT / name for name in listed.decode().split("\0") if name]


def outside_references(path: Path) -> list[str]:
    """``"line: text"`` for every line of a text file that points outside the repository."""
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return []                                      # binary (the .mat file, PNGs)
    found = []
    for number, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), start=1):
        if number == 1 and SHEBANG.match(line):
            continue
        if OUTSIDE.search(line):
            found.append(f"{number}: {line.strip()[:160]}")
    return found


def test_the_pattern_catches_what_it_should(tmp_path):
    bad = tmp_path / "bad.py"
    sibling, work = "/".join(["..", "shared"]), "/".join(["", "work", "shared"])   # not spelled out here
    bad.write_text(f'A = "{sibling}/paper/x.json"\nB = Path("{work}/data")\n'
                   'C = REPO_ROOT.parent / "shared"\nD = "renderer: /usr/bin/chromium"\n'
                   'E = "file:///opt/x"\nF = "--results /shared/latentpi_results"\n')
    assert len(outside_references(bad)) == 6
    good = tmp_path / "good.py"
    good.write_text('#!/usr/bin/env bash\nA = REPO_ROOT / "figures"\nB = "tcp://head:8786"\n'
                    'C = "~/.cache/latentpi"\nD = "$CLUSTER_FS/latentpi_results"\nE = "figures/quick/x.png"\n')
    assert outside_references(good) == []


def test_no_tracked_file_points_outside_the_repository():
    this_file = Path(__file__).resolve()                 # it spells the patterns out to test them
    offenders = {str(path.relative_to(config.REPO_ROOT)): lines
                 for path in tracked_files()
                 if path.is_file() and path.resolve() != this_file and (lines := outside_references(path))}
    assert not offenders, f"tracked files that point outside the repository: {offenders}"


def test_no_stray_files_at_the_top_level():
    top = {path.relative_to(config.REPO_ROOT).parts[0] for path in tracked_files()}
    assert top <= TOP_LEVEL, f"unexpected top-level entries: {sorted(top - TOP_LEVEL)}"


def test_the_package_data_is_tracked():
    names = {str(path.relative_to(config.REPO_ROOT)) for path in tracked_files()}
    for needed in ("latentpi_lite/data/paper_tables.json",
                   "latentpi_lite/data/character_trajectories/trajectories_train.mat",
                   "latentpi_lite/data/character_trajectories/README.md"):
        assert needed in names, f"{needed} is not tracked: a clone would lack it"
