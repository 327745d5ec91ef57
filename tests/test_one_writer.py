"""One writer per file: a file a ``reproduce`` stage writes is written by no other code path.

Notebooks draw with the stages' functions and, where they write a stage's file, call the stage's
own writer (``notebook01.write_figure``, ``notebook02.write_figures``, ``tables.write_table``,
``table3.write_table_3``, ``figures.write_fig2_files``, ...); they never save such a file with a
generic ``save_figure`` / ``write_text`` of their own, so the stage and the notebook cannot disagree.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: What the committed full-profile run's stages wrote (stage -> file names).
RUN_RECORD = REPO / "figures" / "reproduce_run.provenance.json"
#: Generic writers: a call of one of these with a literal file name writes that file directly.
GENERIC_WRITERS = ("save_figure", "write_text", "atomic_write_text", "atomic_write_bytes", "savefig")


def stage_files() -> set[str]:
    stages = json.loads(RUN_RECORD.read_text())["stages"]
    return {name for entry in stages.values() for name in entry["files"]}


def literal_writes(source: str) -> list[tuple[str, str]]:
    """``(writer, file name)`` of every call of a generic writer whose arguments include a string
    literal that looks like a file name (``name.ext``)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name in GENERIC_WRITERS:
                for arg in node.args:
                    if isinstance(arg, ast.Constant) and isinstance(arg.value, str) \
                            and re.fullmatch(r"[\w.-]+\.\w+", arg.value):
                        found.append((name, arg.value))
    return found


def notebook_sources() -> dict[str, str]:
    sources = {}
    for path in sorted((REPO / "notebooks").glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        code = ["".join(cell["source"]) for cell in cells if cell["cell_type"] == "code"]
        sources[path.name] = "\n".join(line for block in code for line in block.splitlines()
                                       if not line.lstrip().startswith(("%", "!")))
    return sources


def test_the_finder_sees_a_direct_write():
    assert literal_writes('CTX.save_figure(fig, "01_stability.png")\nx.write_text("table_1a.md", t)') == \
        [("save_figure", "01_stability.png"), ("write_text", "table_1a.md")]
    assert literal_writes('notebook01.write_figure(CTX, "01_stability.png")') == []


def test_no_notebook_writes_a_stage_file_itself():
    files = stage_files()
    assert {"01_stability.png", "table_1a.md", "fig2_frechet.png", "05_data_letters.png"} <= files
    direct = {notebook: [name for _, name in literal_writes(source) if name in files]
              for notebook, source in notebook_sources().items()}
    assert not any(direct.values()), f"notebooks write stage files with a generic writer: {direct}"
