"""Errors that name the file: failed atomic writes, a run record that cannot be written, damaged or
changed letter data (refused up front, before the Fig. 2 jobs are listed)."""

from __future__ import annotations

import errno
import os
import zlib
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from latentpi_lite import config, provenance
from latentpi_lite.context import RunContext
from latentpi_lite.experiments.letters import figures as exl
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.pipeline import reproduce
from latentpi_lite.tasks.letters import files as letters_files, reading
from latentpi_lite.tasks.letters import reading

PACKAGED = letters_files.PACKAGED_HALF_PATH


def _raise_on(name: str, error: OSError, real=os.replace):
    """A stand-in for ``os.replace`` that raises ``error`` when the destination is named ``name``."""
    def fake(source, destination, *args, **kwargs):
        if Path(destination).name == name:
            raise error
        return real(source, destination, *args, **kwargs)
    return fake


def _always(error: OSError):
    def fake(*args, **kwargs):
        raise error
    return fake


# ------------------------------------------------------------------------------ atomic writes

def test_a_full_disk_names_the_destination_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    target = tmp_path / "figures" / "table.md"
    provenance.atomic_write_text(target, "old")
    original = OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(provenance.os, "fsync", _always(original))
    with pytest.raises(OSError) as caught:
        provenance.atomic_write_text(target, "new")
    assert caught.value.errno == errno.ENOSPC
    assert caught.value.filename == str(target)
    assert str(target) in str(caught.value) and "No space left on device" in str(caught.value)
    assert caught.value.__cause__ is original
    assert sorted(p.name for p in target.parent.iterdir()) == ["table.md"]       # no .tmp left
    assert target.read_text() == "old"                                          # the old file intact


def test_a_refused_replace_keeps_the_error_subclass_and_names_the_path(tmp_path, monkeypatch):
    target = tmp_path / "record.json"
    original = PermissionError(errno.EACCES, "Permission denied", "/some/tmp/name", None, str(target))
    monkeypatch.setattr(provenance.os, "replace", _raise_on("record.json", original))
    with pytest.raises(PermissionError) as caught:
        provenance.atomic_write_json(target, {"a": 1})
    assert caught.value.errno == errno.EACCES and caught.value.filename == str(target)
    assert str(target) in str(caught.value) and caught.value.__cause__ is original
    assert list(tmp_path.iterdir()) == []


def test_an_error_without_errno_still_names_the_path(tmp_path, monkeypatch):
    target = tmp_path / "x.bin"
    monkeypatch.setattr(provenance.os, "fsync", _always(OSError("device went away")))
    with pytest.raises(OSError, match=r"could not write .*x\.bin: device went away"):
        provenance.atomic_write_bytes(target, b"data")
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_folder_names_the_destination(tmp_path, monkeypatch):
    monkeypatch.setattr(provenance.tempfile, "mkstemp", _always(OSError(errno.ENOSPC, "No space left on device")))
    target = tmp_path / "sub" / "y.txt"
    with pytest.raises(OSError) as caught:
        provenance.atomic_write_text(target, "y")
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(target)


# ------------------------------------------------------------------ the reproduce run record

def test_a_run_record_that_cannot_be_written_still_prints_the_summary(tmp_path, monkeypatch, capsys):
    figures = tmp_path / "figures"
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(figures))
    full = OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(provenance.os, "replace", _raise_on(reproduce.RUN_PROVENANCE, full))
    code = reproduce.main(["reproduce", "--profile", "quick", "--only", "notebook01",
                           "--results", str(tmp_path / "results")])
    captured = capsys.readouterr()
    output = captured.out + captured.err
    assert code == 1
    assert "stage" in captured.out and "notebook01  ok" in captured.out                 # the summary table
    assert "done in" in captured.out
    record = figures / reproduce.RUN_PROVENANCE
    lines = [line for line in captured.err.splitlines() if "could not write" in line]
    assert lines == [f"ERROR: could not write the run record {record}: No space left on device"]
    assert "Traceback" not in output
    assert sorted(figures.glob("01_*.png")), "the stage's figures were written"
    assert not record.exists() and not list(figures.glob(".*.tmp"))


def test_a_run_record_that_cannot_be_written_before_the_report_is_said_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path))
    full = OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(provenance.os, "replace", _raise_on(reproduce.RUN_PROVENANCE, full))
    seen = {}

    def fake_report(ctx, produced, stage_runs):
        seen.update(stage_runs)
        return None

    monkeypatch.setattr(reproduce, "stage_functions", lambda: {"first": lambda *a, **k: None, "report": None})
    monkeypatch.setattr(reproduce, "_run_report", fake_report)
    assert reproduce.main(["reproduce", "--profile", "quick"]) == 1
    captured = capsys.readouterr()
    assert "first" in seen                      # the report still sees this run's stages
    assert captured.err.count("could not write the run record") == 1
    assert "Traceback" not in captured.out + captured.err


# ------------------------------------------------------------------------------ letter data

def _copy(data: bytes, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def _corrupted(data: bytes, offset: int) -> bytes:
    damaged = bytearray(data)
    for index in range(offset, offset + 64):
        damaged[index] ^= 0x5A
    return bytes(damaged)


@pytest.mark.parametrize("damage, cause", [
    (lambda data: data[: len(data) // 2], OSError),                 # truncated: scipy's OSError
    (lambda data: _corrupted(data, 1000), zlib.error),              # a damaged compressed block
    (lambda data: b"not a MATLAB file " * 40, ValueError),         # garbage
    (lambda data: b"", Exception),                                 # empty
])
def test_a_damaged_letter_file_is_a_value_error_naming_it(tmp_path, damage, cause):
    path = _copy(damage(PACKAGED.read_bytes()), tmp_path / "copy of letters.mat")   # no pinned hash
    with pytest.raises(ValueError) as caught:
        reading.read_letters_mat(path)
    assert str(path) in str(caught.value) and "not a readable MATLAB .mat file" in str(caught.value)
    assert isinstance(caught.value.__cause__, cause)


def test_a_packaged_name_with_other_bytes_is_refused_naming_path_and_both_hashes(tmp_path):
    path = _copy(PACKAGED.read_bytes()[:100_000], tmp_path / letters_files.LABELLED_HALF_FILENAME)
    found = letters_files.sha256_of_file(path)
    with pytest.raises(letters_files.LettersChecksumError) as caught:
        reading.read_letters_mat(path)
    message = str(caught.value)
    assert str(path) in message and letters_files.LABELLED_HALF_SHA256 in message and found in message


def test_the_uci_file_hash_is_pinned_and_checked(tmp_path):
    assert len(letters_files.UCI_MAT_SHA256) == 64 and len(letters_files.UCI_ARCHIVE_SHA256) == 64
    assert letters_files.KNOWN_SHA256[letters_files.UCI_MAT_FILENAME] == letters_files.UCI_MAT_SHA256
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = np.zeros((3, 4))
    key = np.empty((1, 1), dtype=object)
    key[0, 0] = "a"
    path = tmp_path / letters_files.UCI_MAT_FILENAME
    scipy.io.savemat(path, {"mixout": cell, "consts": {"charlabels": np.ones((1, 1)), "key": key}})
    with pytest.raises(letters_files.LettersChecksumError, match=letters_files.UCI_MAT_SHA256) as caught:
        reading.read_letters_mat(path)
    assert str(path) in str(caught.value)
    assert len(reading.read_letters_mat(path, check_hash=False)) == 1


def test_the_packaged_half_wins_over_a_file_in_the_user_cache(tmp_path, monkeypatch):
    cache_home = tmp_path / "cache"
    cached = _copy(b"whatever", letters_files.default_cache_dir(cache_home) / letters_files.UCI_MAT_FILENAME)
    assert letters_files.known_locations(cache_home) == [PACKAGED, cached]
    assert letters_files.find_letters_file(cache_home=cache_home) == PACKAGED
    assert letters_files.find_letters_file(search_locations=[tmp_path / "gone.mat", cached]) == cached


def test_a_damaged_letter_file_fails_the_fig2_listing_up_front(tmp_path, monkeypatch):
    bad = _copy(PACKAGED.read_bytes()[:200_000], tmp_path / "letters.mat")
    ran = []
    monkeypatch.setattr(letters_job, "letter_job", lambda job, results_dir, data_file: ran.append(job))
    with pytest.raises(ValueError, match=r"letters\.mat: not a readable MATLAB \.mat file"):
        exl.fig2_jobs(letters_settings.fig2_settings("quick"), bad)
    with pytest.raises(ValueError, match=str(bad)):
        exl.run_fig2_jobs(letters_settings.fig2_settings("quick"),
                          RunContext("quick", tmp_path / "figures", tmp_path / "results", letters_file=bad),
                          progress=False)
    assert ran == [] and not (tmp_path / "results").exists()

    changed = _copy(PACKAGED.read_bytes()[:200_000], tmp_path / "data" / letters_files.LABELLED_HALF_FILENAME)
    with pytest.raises(letters_files.LettersChecksumError, match=letters_files.LABELLED_HALF_SHA256):
        exl.fig2_jobs(letters_settings.fig2_settings("quick"), changed)

    with pytest.raises(letters_files.LettersDataNotFoundError, match=r"missing\.mat"):
        exl.fig2_jobs(letters_settings.fig2_settings("quick"), tmp_path / "missing.mat")


def test_a_good_letter_file_is_read_once_however_often_the_jobs_are_listed(tmp_path, monkeypatch):
    good = _copy(PACKAGED.read_bytes(), tmp_path / "good" / "letters.mat")
    calls = []
    real_read = reading.read_letters_mat
    monkeypatch.setattr(reading, "read_letters_mat", lambda path, **kw: calls.append(path) or real_read(path, **kw))
    first = exl.fig2_jobs(letters_settings.fig2_settings("quick"), good)
    second = exl.fig2_jobs(letters_settings.fig2_settings("quick"), good)
    assert calls == [good]
    assert [job.input_hash("letters_data") for job in first + second] == [letters_files.LABELLED_HALF_SHA256] * len(first) * 2


def test_the_fig2_stage_fails_once_with_the_file_named(tmp_path, monkeypatch, capsys):
    bad = _copy(_corrupted(PACKAGED.read_bytes(), 1000), tmp_path / "letters.mat")
    monkeypatch.setenv(config.LETTERS_PATH_ENV_VAR, str(bad))          # the entry point reads it
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path / "figures"))
    assert reproduce.main(["reproduce", "--profile", "quick", "--only", "fig2",
                           "--results", str(tmp_path / "results")]) == 1
    out = capsys.readouterr().out
    failures = [line for line in out.splitlines() if line.startswith("FAILED (fig2)")]
    assert len(failures) == 1
    assert f"FAILED (fig2): ValueError: {bad}: not a readable MATLAB .mat file" in failures[0]
    assert not (tmp_path / "results" / letters_job.EXPERIMENT).exists()          # no job ran
