"""What a ``reproduce`` stage returns: the files it wrote and the sweep records it produced.

Every stage function has the signature ``stage(ctx) -> StageOutput``: the run context
(:class:`latentpi_lite.context.RunContext`: profile, folders, command, how sweeps run) arrives
as a value, built once at the entry point; the stage writes through it (``ctx.write_text``,
``ctx.save_figure``) and runs its sweeps with ``ctx.sweep_args()``. The records
(per experiment folder, e.g. ``"fetchpush"``) let later stages, the report above all, use what a
stage computed without running anything again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class StageOutput:
    """``files``: the paths written; ``records``: experiment -> the sweep records behind them."""

    files: list[Path]
    records: dict[str, list[dict]] = field(default_factory=dict)
