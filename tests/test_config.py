import json
import os

import numpy as np
import pytest
import torch

from latentpi_lite import config, provenance
from latentpi_lite.context import RunContext


def _profile(**environ) -> str:
    return RunContext.from_environment(environ=environ).profile


def test_the_profile_is_read_from_the_variables(tmp_path):
    folders = {config.FIGURES_ENV_VAR: str(tmp_path / "f"), config.RESULTS_ENV_VAR: str(tmp_path / "r")}
    assert _profile(LATENTPI_QUICK="0", **folders) == "full"
    assert _profile(LATENTPI_QUICK="1", **folders) == "quick"
    assert _profile(**folders) == "quick"                                    # unset: quick, full is chosen
    assert not RunContext.from_environment(environ=dict(folders, LATENTPI_QUICK="0")).is_quick
    with pytest.raises(ValueError, match="maybe"):
        _profile(LATENTPI_QUICK="maybe", **folders)
    assert _profile(LATENTPI_QUICK="1", LATENTPI_PROFILE="paper", **folders) == "paper"   # its own variable wins
    with pytest.raises(ValueError, match="LATENTPI_PROFILE='huge'"):
        _profile(LATENTPI_PROFILE="huge", **folders)
    with pytest.raises(ValueError, match="medium"):
        RunContext.from_environment(profile="medium", environ=folders)


def test_the_default_folders_are_the_profiles(monkeypatch, tmp_path):
    monkeypatch.setattr(config, "REPO_ROOT", tmp_path)
    ctx = RunContext.from_environment(environ={"LATENTPI_PROFILE": "paper"})
    assert ctx.profile == "paper" and not ctx.is_quick
    assert ctx.results_dir == tmp_path / "results" / "paper" and ctx.figures_dir == tmp_path / "figures" / "paper"
    given = RunContext.from_environment(profile="full", results_dir=tmp_path / "mine",
                                        environ={config.RESULTS_ENV_VAR: str(tmp_path / "theirs")})
    assert given.results_dir == tmp_path / "mine"                            # an argument wins over its variable


def test_set_seed_repeats_every_generator():
    config.set_seed(7)
    first = (np.random.rand(3), torch.rand(3))
    config.set_seed(7)
    second = (np.random.rand(3), torch.rand(3))
    np.testing.assert_array_equal(first[0], second[0])
    assert torch.equal(first[1], second[1])
    with pytest.raises(ValueError, match="-1"):
        config.set_seed(-1)


def test_output_folders_are_checked(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="the cache '.*file' exists and is not a folder"):
        config.ensure_dir(tmp_path / "file", "the cache")
    with pytest.raises(ValueError, match="the cache: an empty path"):
        config.ensure_dir("", "the cache")
    with pytest.raises(ValueError, match="cannot be created"):
        config.ensure_dir(tmp_path / "file" / "below", "the cache")
    with pytest.raises(ValueError, match="'/proc' is not writable"):
        config.check_writable("/proc", "the cache")
    assert config.check_writable(tmp_path / "new" / "deep", "the cache").is_dir()
    assert [p.name for p in (tmp_path / "new" / "deep").iterdir()] == []        # the probe is gone
    with pytest.raises(ValueError, match=r"\$LATENTPI_RESULTS_DIR '.*file' exists and is not a folder"):
        RunContext.from_environment(environ={config.RESULTS_ENV_VAR: str(tmp_path / "file")})


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "sub" / "x.json"
    provenance.atomic_write_json(target, {"a": 1})
    provenance.atomic_write_json(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 2}
    assert [p.name for p in target.parent.iterdir()] == ["x.json"]


def test_save_figure_writes_provenance(tmp_path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = provenance.save_figure(fig, "00_test.png", tmp_path, command="pytest", wall_time_s=1.5, profile="quick")
    plt.close(fig)
    record = json.loads(provenance.provenance_path(path).read_text())
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert record["command"] == "pytest" and record["profile"] == "quick" and record["wall_time_s"] == 1.5
    for key in ("git", "date_utc", "machine", "versions"):
        assert key in record
    with pytest.raises(ValueError, match="bare file name"):
        provenance.save_figure(fig, "../escape.png", tmp_path)


def test_dirty_means_code_changed_not_the_figures_a_run_rewrites(tmp_path, monkeypatch):
    import subprocess

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "table.md").write_text("old\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    monkeypatch.setattr(config, "REPO_ROOT", tmp_path)
    assert provenance.git_commit()["dirty"] is False
    (tmp_path / "figures" / "table.md").write_text("new\n")
    assert provenance.git_commit()["dirty"] is False                 # an output, rewritten by the run
    (tmp_path / "code.py").write_text("x = 2\n")
    assert provenance.git_commit()["dirty"] is True
