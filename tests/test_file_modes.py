"""Written files get the mode the umask says: results, records, tables and models are created with
``0o666 & ~umask``, as ``open`` would, not with mkstemp's 0600."""

from __future__ import annotations

import os

import pytest

from latentpi_lite import provenance
from latentpi_lite.runner import sweep
from latentpi_lite.runner.jobs import Job, result_path

from sweep_stand_ins import echo_job, tiny_trainer  # noqa: E402  (tests/ is on sys.path under pytest)


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_written_files_get_the_mode_the_umask_says(tmp_path, umask, mode):
    """Results, records, tables and models get ``0o666 & ~umask`` (not mkstemp's 0600)."""
    previous = os.umask(umask)
    try:
        assert provenance.current_umask() == umask
        written = [provenance.atomic_write_text(tmp_path / "table.md", "x"),
                   provenance.atomic_write_json(tmp_path / "table.md.provenance.json", {"a": 1}),
                   tiny_trainer().save(tmp_path / "model.pt"), tmp_path / "model.pt.json"]
        job = Job("modes", "toy", "m", None, 1.0, 0, "quick")
        sweep.run_jobs([job], echo_job, results_dir=tmp_path / "results", progress=False)
        written.append(result_path(job, tmp_path / "results"))
    finally:
        os.umask(previous)
    for path in written:
        assert path.stat().st_mode & 0o777 == mode, (path, oct(path.stat().st_mode))
