import json
import os

import numpy as np
import pytest
import torch

from latentpi_lite import config, provenance

from latentpi_lite import context


def test_is_quick_reads_the_variable(monkeypatch):
    monkeypatch.delenv("LATENTPI_PROFILE", raising=False)
    monkeypatch.setenv("LATENTPI_QUICK", "0")
    assert not context.is_quick() and context.profile_name() == "full"
    monkeypatch.setenv("LATENTPI_QUICK", "1")
    assert context.is_quick() and context.profile_name() == "quick"
    monkeypatch.delenv("LATENTPI_QUICK")
    assert context.is_quick() and context.profile_name() == "quick"      # unset: quick, full is chosen
    monkeypatch.setenv("LATENTPI_QUICK", "maybe")
    with pytest.raises(ValueError, match="maybe"):
        context.is_quick()


def test_set_profile_rejects_unknown_names():
    with pytest.raises(ValueError, match="medium"):
        context.set_profile("medium")


def test_the_paper_profile_is_named_by_its_own_variable_and_set_profile_keeps_both_consistent(monkeypatch, tmp_path):
    monkeypatch.setenv("LATENTPI_QUICK", "1")
    monkeypatch.setenv("LATENTPI_PROFILE", "paper")
    monkeypatch.delenv(config.RESULTS_ENV_VAR)
    monkeypatch.setattr(config, "REPO_ROOT", tmp_path)
    assert context.profile_name() == "paper" and not context.is_quick()
    assert context.results_dir() == tmp_path / "results" / "paper"
    monkeypatch.setenv("LATENTPI_PROFILE", "huge")
    with pytest.raises(ValueError, match="LATENTPI_PROFILE='huge'"):
        context.profile_name()
    for name in config.PROFILE_NAMES:
        context.set_profile(name)
        assert context.profile_name() == name
    context.set_profile("quick")
    assert "LATENTPI_PROFILE" not in os.environ
    with context.profile_scope("paper"):
        assert context.profile_name() == "paper"
    assert context.profile_name() == "quick" and "LATENTPI_PROFILE" not in os.environ
    with pytest.raises(RuntimeError), context.profile_scope("full"):
        raise RuntimeError("restored on errors too")
    assert context.profile_name() == "quick"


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
    monkeypatch.setenv(config.RESULTS_ENV_VAR, str(tmp_path / "file"))
    with pytest.raises(ValueError, match=r"\$LATENTPI_RESULTS_DIR '.*file' exists and is not a folder"):
        context.results_dir()


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "sub" / "x.json"
    provenance.atomic_write_json(target, {"a": 1})
    provenance.atomic_write_json(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 2}
    assert [p.name for p in target.parent.iterdir()] == ["x.json"]


def test_save_figure_writes_provenance(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path))
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = provenance.save_figure(fig, "00_test.png", command="pytest", wall_time_s=1.5)
    plt.close(fig)
    record = json.loads(provenance.provenance_path(path).read_text())
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert record["command"] == "pytest" and record["profile"] == "quick" and record["wall_time_s"] == 1.5
    for key in ("git", "date_utc", "machine", "versions"):
        assert key in record
    with pytest.raises(ValueError, match="bare file name"):
        provenance.save_figure(fig, "../escape.png")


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
