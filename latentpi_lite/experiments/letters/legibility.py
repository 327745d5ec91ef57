"""Fig. 2's letters, read: what each model wrote without noise, saved, and classified against the data.

:func:`generated_letters` gathers one noise-free letter per head x letter x seed from
:class:`~latentpi_lite.experiments.letters.stats.Fig2Results` as the arrays of
``figures/fig2_generated.npz``; :func:`legibility_rows` reads each with the validated 1-nearest-
neighbour classifier (:func:`latentpi_lite.tasks.letters.legibility.validated_classifier`: references = a
stratified 75 % of the data, its accuracy checked on the other 25 %) and its shape error;
:func:`legibility_summary` counts, per head and letter, the seeds whose letter is read as
itself; :func:`write_legibility_files` writes ``fig2_legibility.csv`` (one row per head, letter,
seed), ``fig2_legibility.md`` (the summary, the classifier's check) and the ``.npz``, each with
provenance. The PI head's letters under the other window convention (the labelled ablation of
:attr:`Fig2Settings.reset_window_on_switch`) are rows with ``variant`` naming it.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite import provenance
from latentpi_lite.context import RunContext
from latentpi_lite.experiments import methods
from latentpi_lite.experiments.letters.stats import Fig2Results
from latentpi_lite.tasks.letters import legibility as letters_legibility, preprocessing as letters_prep

GOAL_FRACTION = 0.9          # a head writes a letter legibly when >= 90 % of its seeds' letters read right
DEPLOYED = "deployed"


def ablation_variant(results: Fig2Results) -> str:
    """The label of the ablation rows: ``"ablation: window reset on switch"`` or ``"... not reset"``."""
    return "ablation: window " + ("reset on switch" if results.ablation_reset else "not reset")


def generated_letters(results: Fig2Results) -> dict[str, np.ndarray]:
    """The contents of ``fig2_generated.npz``, one noise-free letter per head x letter x seed:

    ========== ============== ==========================================================
    key        shape          meaning
    ========== ============== ==========================================================
    positions  ``(n, T, 2)``  pen x, y in the data's position units (the cumulative sum
                              of the file's velocities); NaN after each letter's end
    letter     ``(n,)`` str   the letter asked for
    head       ``(n,)`` str   ``latent_p`` or ``latent_pi``
    seed       ``(n,)`` int   the model seed
    ========== ============== ==========================================================
    """
    entries = [(method, letter, seed, results.noise_free_paths[(letter, method)][index])
               for method in results.methods for letter in results.letters
               for index, seed in enumerate(results.seeds[method])]
    n_steps = max(len(path) for *_, path in entries)
    positions = np.full((len(entries), n_steps, 2), np.nan)
    for row, (*_, path) in enumerate(entries):
        positions[row, :len(path)] = path[:, :2]
    return {"positions": positions,
            "letter": np.array([letter for _, letter, _, _ in entries]),
            "head": np.array([method for method, *_ in entries]),
            "seed": np.array([seed for _, _, seed, _ in entries], dtype=np.int64)}


def legibility_rows(results: Fig2Results, sequences: letters_prep.LetterSequences,
                    classifier: letters_legibility.LetterClassifier | None = None,
                    report: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """One row per variant, head, letter and seed: ``read_as`` (the classifier's letter),
    ``legible`` (read as itself), ``shape_error`` (data units, to the nearest reference of the
    letter after centring), ``size_ratio`` (RMS radius over the letter's median) and, beside them,
    the held-out data's own shape error (``data_shape_error_median`` / ``_q90``)."""
    if classifier is None or report is None:
        classifier, report = letters_legibility.validated_classifier(sequences)
    sets = [(DEPLOYED, results.noise_free_paths)]
    if results.ablation_paths:
        sets.append((ablation_variant(results), results.ablation_paths))
    rows = []
    for variant, paths_by_key in sets:
        for method in results.methods:
            for letter in results.letters:
                if (letter, method) not in paths_by_key:
                    continue
                paths = paths_by_key[(letter, method)]                      # (S, T, 3)
                read, _ = classifier.classify(paths)
                names = [letter] * len(paths)
                errors = classifier.shape_error(paths, names)
                sizes = classifier.size_ratio(paths, names)
                for index, seed in enumerate(results.seeds[method]):
                    rows.append({"variant": variant, "method": method, "letter": letter, "seed": int(seed),
                                 "read_as": str(read[index]), "legible": bool(read[index] == letter),
                                 "shape_error": float(errors[index]), "size_ratio": float(sizes[index]),
                                 "data_shape_error_median": report["data_shape_error"][letter]["median"],
                                 "data_shape_error_q90": report["data_shape_error"][letter]["q90"]})
    return rows


def legibility_summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per variant, head and letter: ``n_seeds``, ``fraction_legible``, ``meets_goal``
    (>= :data:`GOAL_FRACTION`), the shape error's median and worst over seeds."""
    keys = sorted({(row["variant"] != DEPLOYED, row["variant"], row["method"], row["letter"]) for row in rows})
    summary = []
    for _, variant, method, letter in keys:
        group = [row for row in rows if (row["variant"], row["method"], row["letter"]) == (variant, method, letter)]
        errors = np.array([row["shape_error"] for row in group])
        fraction = float(np.mean([row["legible"] for row in group]))
        summary.append({"variant": variant, "method": method, "letter": letter, "n_seeds": len(group),
                        "fraction_legible": fraction, "meets_goal": fraction >= GOAL_FRACTION,
                        "shape_error_median": float(np.median(errors)), "shape_error_max": float(errors.max()),
                        "data_shape_error_median": group[0]["data_shape_error_median"]})
    return summary


def legibility_markdown(rows: list[dict[str, Any]], report: dict[str, Any]) -> str:
    """The table of ``fig2_legibility.md``: the classifier's held-out check, then per head and
    letter the share of seeds read right and the shape errors, then each seed's reading."""
    lines = ["# Fig. 2: are the noise-free letters legible?", "",
             f"Classifier: 1-nearest-neighbour on x-y pen paths resampled to {report['n_points']} points in "
             f"time, centred and divided by their RMS radius; references: {report['n_references']} data "
             f"samples (stratified, seed {report['seed']}). Held-out check on the other {report['n_held_out']}: "
             f"accuracy {report['accuracy']:.1%} ("
             + ", ".join(f"'{k}' {v:.0%}" for k, v in report["accuracy_by_letter"].items()) + ").",
             "Shape error: mean distance (data units) between the centred, time-resampled path and the "
             "nearest centred reference of the same letter; the held-out data's own median is beside it.",
             f"Goal: a head writes a letter legibly when >= {GOAL_FRACTION:.0%} of its seeds are read as "
             "that letter.", "",
             "| variant | head | letter | legible (seeds) | shape error median (worst) | data's median | goal |",
             "|---|---|---|---|---|---|---|"]
    for row in legibility_summary(rows):
        n_legible = round(row["fraction_legible"] * row["n_seeds"])
        lines.append(f"| {row['variant']} | {methods.LABELS[row['method']]} | {row['letter']} | "
                     f"{n_legible}/{row['n_seeds']} | {row['shape_error_median']:.1f} ({row['shape_error_max']:.1f}) | "
                     f"{row['data_shape_error_median']:.1f} | {'met' if row['meets_goal'] else 'NOT met'} |")
    lines += ["", "Each seed's letter as read (deployed models):", "",
              "| head | letter | " + " | ".join("seed " + str(s) for s in sorted({r["seed"] for r in rows})) + " |",
              "|---|---|" + "---|" * len({r["seed"] for r in rows})]
    for method in sorted({r["method"] for r in rows}):
        for letter in sorted({r["letter"] for r in rows}):
            cells = [f"{r['read_as']} ({r['shape_error']:.1f})" for r in rows
                     if (r["variant"], r["method"], r["letter"]) == (DEPLOYED, method, letter)]
            lines.append(f"| {methods.LABELS[method]} | {letter} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_legibility_files(results: Fig2Results, sequences: letters_prep.LetterSequences, rows_to_csv,
                           ctx: RunContext, *, wall_time_s: float | None = None, **extra: Any) -> list[Path]:
    """``fig2_legibility.csv``, ``fig2_legibility.md`` and ``fig2_generated.npz`` in ``ctx.figures_dir``,
    each with provenance (``extra`` included); returns their paths."""
    classifier, report = letters_legibility.validated_classifier(sequences)
    rows = legibility_rows(results, sequences, classifier, report)
    extra = {**extra, "classifier": report}
    written = [ctx.write_text(name, text, wall_time_s=wall_time_s, **extra)
               for name, text in (("fig2_legibility.csv", rows_to_csv(rows)),
                                  ("fig2_legibility.md", legibility_markdown(rows, report)))]
    buffer = io.BytesIO()
    np.savez(buffer, **generated_letters(results))
    path = provenance.atomic_write_bytes(ctx.figures_dir / "fig2_generated.npz", buffer.getvalue())
    provenance.write_provenance(path, wall_time_s=wall_time_s, units="data position units "
                                "(cumulative sum of the file's velocities); NaN after each letter's end",
                                **ctx.provenance_args(), **extra)
    written.append(path)
    return written
