"""``figures/report.md``: every table cell beside the paper's, and the paper's five claims judged.

A claim is judged from the per-seed results the other stages cached (the FetchPush sweep for
Tables I-II, the letter sweep for Fig. 2). Each claim is a list of *comparisons*: one method
against another in one cell, e.g. "Table Ia, C = 20: latent PI > latent P". A comparison
bootstraps the difference of the two methods' means over seeds
(:func:`latentpi_lite.core.metrics.bootstrap_difference`: 95 % percentile interval, 10 000
resamples, seeds resampled independently per method, since different seeds train different
models) and turns its interval into a verdict (:func:`latentpi_lite.core.metrics.claim_verdict`):

* ``reproduced``: the whole interval lies where the claim says;
* ``not reproduced``: the whole interval lies on the other side;
* ``inconclusive``: the interval straddles the boundary (too few seeds or too small a gap).

A claim is reproduced when all of its comparisons are, not reproduced when any one of them is,
and inconclusive otherwise. "On par" in a claim means a difference within
:data:`ON_PAR_MARGIN_POINTS` percentage points (about the paper's own std over seeds). Each
comparison also reports the probability of improvement: the share of bootstrap replicates in
which the first method's mean beats the second's.

Fig. 2's claim is judged where the paper measured it, in each model's latent space, at every
noise level above zero (the mean over time of the per-step Fréchet distance, one value per
model seed). The same comparisons in the shared 3-D position space are reported beside it as a
check that the verdict is not an artefact of latent scaling; they do not enter the verdict.

:func:`write_report` is the ``reproduce`` stage; it also writes ``report_claims.json`` (the
verdicts and every comparison, for notebooks and the README).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite import config, provenance
from latentpi_lite.core import metrics
from latentpi_lite.experiments.paper import claims as paper_claims
from latentpi_lite.experiments import fetchpush_tables as ef

from latentpi_lite.experiments.methods import LABELS as METHOD_LABELS  # "latent_pi" -> "latent PI", ...

ON_PAR_MARGIN_POINTS = 2.0
"""Percentage points within which two methods count as on par (the paper's stds are 1-6 points)."""

VERDICTS = ("reproduced", "not reproduced", "inconclusive")
TABLE_LABELS = {"table_1a": "Table Ia", "table_1b": "Table Ib", "table_2a": "Table IIa", "table_2b": "Table IIb"}

#: The paper's five claims, in its order (package data, :mod:`latentpi_lite.experiments.paper`).
CLAIM_TEXTS = paper_claims()

_DIRECTION_WORDS = {"greater": ">", "less": "<", "equal_or_greater": ">= (on par or better)",
                    "equal_or_less": "<= (on par or below)", "equal": "on par with"}


@dataclass
class Comparison:
    """``a`` against ``b`` in one cell: what the claim says of ``mean(a) - mean(b)``, and the verdict."""

    source: str                        # e.g. "Table Ia, C = 20"
    a_label: str
    b_label: str
    direction: str                     # a metrics.claim_verdict direction
    margin: float
    a_values: list[float]              # per seed
    b_values: list[float]
    mean_diff: float = float("nan")
    ci_low: float = float("nan")
    ci_high: float = float("nan")
    prob_improvement: float = float("nan")
    verdict: str = "inconclusive"

    def judge(self) -> "Comparison":
        if len(self.a_values) < 2 or len(self.b_values) < 2:
            self.verdict = "inconclusive"          # a bootstrap over one seed says nothing
            return self
        diff = metrics.bootstrap_difference(self.a_values, self.b_values)
        self.mean_diff, self.ci_low, self.ci_high = diff["mean_diff"], diff["ci_low"], diff["ci_high"]
        self.prob_improvement = diff["prob_improvement"]
        self.verdict = metrics.claim_verdict(diff, direction=self.direction, margin=self.margin)
        return self

    @property
    def statement(self) -> str:
        margin = f" ± {self.margin:g}" if self.margin and self.direction.startswith("equal") else ""
        return f"{self.source}: {self.a_label} {_DIRECTION_WORDS[self.direction]}{margin} {self.b_label}"


@dataclass
class ClaimResult:
    number: int
    text: str
    verdict: str
    comparisons: list[Comparison]
    checks: list[Comparison] = field(default_factory=list)     # reported, not part of the verdict
    note: str = ""

    def counts(self) -> dict[str, int]:
        return {verdict: sum(c.verdict == verdict for c in self.comparisons) for verdict in VERDICTS}


def combine_verdicts(verdicts: Iterable[str]) -> str:
    """All reproduced -> reproduced; any not reproduced -> not reproduced; else inconclusive."""
    verdicts = list(verdicts)
    unknown = [v for v in verdicts if v not in VERDICTS]
    if unknown or not verdicts:
        raise ValueError(f"verdicts must be a non-empty list of {VERDICTS}, got {verdicts!r}")
    if all(v == "reproduced" for v in verdicts):
        return "reproduced"
    if any(v == "not reproduced" for v in verdicts):
        return "not reproduced"
    return "inconclusive"


# ------------------------------------------------------------------------------ FetchPush claims

TableValues = dict[str, dict[tuple[str, float], np.ndarray]]
"""table -> (method, column) -> per-seed values (column: C, or the data fraction)."""


def fetchpush_table_values(records: Sequence[dict], settings) -> TableValues:
    """Per-seed values of every cell of the four tables from the FetchPush sweep's records
    (``settings``: the :class:`~latentpi_lite.experiments.fetchpush_tables.FetchPushSettings` behind them)."""
    values: TableValues = {}
    for table in ef.TABLES:
        data = ef.build_table(table, records, settings)
        methods = {cell.row: cell.method for cell in ef.table_cells(table)}
        values[table] = {(methods[row], column): np.array([per_seed[s] for s in sorted(per_seed)])
                         for (row, column), per_seed in data.values.items()}
    return values


def _compare(values: TableValues, table: str, column: float, a: str, b: str, direction: str,
             margin: float = 0.0) -> Comparison:
    label = ef.column_label(table, column) + ("" if ef.TABLE_SPECS[table]["axis"] == "n_skills" else " data")
    return Comparison(f"{TABLE_LABELS[table]}, {label}", METHOD_LABELS[a], METHOD_LABELS[b], direction,
                      margin, values[table][(a, column)].tolist(), values[table][(b, column)].tolist()).judge()


def fetchpush_claims(values: TableValues) -> list[ClaimResult]:
    """Claims 1-4 (Tables Ia, Ib, IIa, IIb), each as its comparisons, judged."""
    margin = ON_PAR_MARGIN_POINTS
    claim1 = [_compare(values, "table_1a", c, "latent_pi", other, "greater")
              for c in (20, 100) for other in ("latent_p", "mdn")]
    claim2 = [_compare(values, "table_1a", c, "latent_pi", other, "equal_or_less", margin)
              for c in (5, 10) for other in ("latent_p", "mdn")]
    claim3 = []
    for table in ("table_1b", "table_2b"):
        claim3 += [_compare(values, table, fraction, "latent_pi", other, "greater")
                   for fraction in (0.5, 0.75, 1.0) for other in ("latent_p", "mdn", "bc")]
        claim3.append(_compare(values, table, 0.25, "latent_p", "latent_pi", "greater"))
    claim4 = [_compare(values, "table_2a", c, "latent_pi", other, "greater")
              for c in (20, 100) for other in ("latent_p", "mdn", "bc")]
    claim4 += [_compare(values, "table_2a", c, "latent_p", "latent_pi", "equal_or_greater", margin)
               for c in (5, 10)]
    notes = {
        3: "Each method at the C the paper reports (MDN 10, latent P and PI 20), on success (Ib) and AUC (IIb).",
        4: "BC (no skills) is IIa's constant row and is compared at every C.",
    }
    return [ClaimResult(number, CLAIM_TEXTS[number - 1], combine_verdicts(c.verdict for c in parts), parts,
                        note=notes.get(number, ""))
            for number, parts in enumerate((claim1, claim2, claim3, claim4), start=1)]


# ------------------------------------------------------------------------------ the letter claim

def letter_comparisons(results, space: str) -> list[Comparison]:
    """P's distance > PI's distance (PI closer to the data) per letter, noise kind and level > 0.

    ``results`` is a :class:`latentpi_lite.experiments.fig2_letters.Fig2Results`; values are each model
    seed's Fréchet distance averaged over the letter's steps.
    """
    from latentpi_lite.experiments import fig2_letters as exl

    comparisons = []
    for letter in results.letters:
        for kind in exl.NOISE_KINDS:
            p_values = exl.mean_over_time(results, space, letter, kind, "latent_p")     # (S, L)
            pi_values = exl.mean_over_time(results, space, letter, kind, "latent_pi")
            for index, level in enumerate(results.levels[kind]):
                if level == 0:
                    continue
                comparisons.append(Comparison(
                    f"Fig. 2 ({space}), letter {letter}, {kind} noise {level:g}",
                    "latent P distance", "latent PI distance", "greater", 0.0,
                    p_values[:, index].tolist(), pi_values[:, index].tolist()).judge())
    return comparisons


def letter_claim(results) -> ClaimResult:
    """Claim 5, judged in latent space; the position-space comparisons ride along as checks."""
    parts = letter_comparisons(results, "latent")
    return ClaimResult(5, CLAIM_TEXTS[4], combine_verdicts(c.verdict for c in parts), parts,
                       checks=letter_comparisons(results, "position"),
                       note="Judged in each model's latent space (the paper's Fig. 2); the position-space "
                            "check uses the shared 3-D pen positions.")


# ------------------------------------------------------------------------------ rendering

def _fmt(value: float, digits: int = 2) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _comparison_table(comparisons: Sequence[Comparison], digits: int = 2) -> list[str]:
    lines = ["| comparison | mean A | mean B | A − B | 95 % CI | P(A > B) | verdict |",
             "|---|---|---|---|---|---|---|"]
    for c in comparisons:
        lines.append(f"| {c.statement} | {_fmt(np.mean(c.a_values), digits)} | {_fmt(np.mean(c.b_values), digits)} "
                     f"| {_fmt(c.mean_diff, digits)} | [{_fmt(c.ci_low, digits)}, {_fmt(c.ci_high, digits)}] "
                     f"| {_fmt(c.prob_improvement)} | {c.verdict} |")
    return lines


def _cells_section(values: TableValues) -> list[str]:
    lines = ["## Every cell: the paper's value and ours", "",
             "Ours: mean ± sample std over model seeds, and the 95 % bootstrap interval of our mean. "
             "\"in CI\": the paper's mean lies inside that interval.", ""]
    for table in ef.TABLES:
        lines += [f"### {ef.TABLE_SPECS[table]['title']}", "",
                  "| method | column | paper | ours | ours − paper | our 95 % CI | in CI |", "|---|---|---|---|---|---|---|"]
        for cell in ef.table_cells(table):
            ours = values[table][(cell.method, cell.column)]
            paper_mean, paper_std = ef.PAPER_VALUES[table][(cell.row, cell.method)][cell.column]
            label = ef.column_label(table, cell.column)
            if len(ours) >= 2:
                ci = metrics.bootstrap_ci(ours)
                interval = f"[{ci['ci_low']:.2f}, {ci['ci_high']:.2f}]"
                inside = "yes" if ci["ci_low"] <= paper_mean <= ci["ci_high"] else "no"
            else:
                interval, inside = "n/a", "n/a"
            lines.append(f"| {cell.row} | {label} | {paper_mean:.2f} ± {paper_std:.2f} | "
                         f"{metrics.format_mean_std(ours)} | {ours.mean() - paper_mean:+.2f} | {interval} | {inside} |")
        lines.append("")
    return lines


def _setup_section(fp, letters) -> list[str]:
    """What the numbers come from: the settings that differ from, or are missing in, the paper
    (``fp``: FetchPush's settings, ``letters``: Fig. 2's)."""
    return ["## What our numbers come from", "",
            f"* FetchPush: {fp.data.n_train_demos} scripted-expert demonstrations = 100 % (the paper's were never "
            f"published), {fp.n_seeds} model seeds per cell, {fp.train.max_epochs} epochs in minibatches of "
            f"{fp.train.batch_size}, latent dim {fp.model.latent_dim}, integral window W = {fp.model.integral_window}, "
            f"{fp.evaluation.n_test_episodes} test episodes per model and noise level, observation-noise grid "
            f"{list(fp.evaluation.noise_levels)} (raw units, on all 28 observed numbers), Adam learning rate "
            f"{fp.train.learning_rate:g} for every method. Latent P / PI: the paper's ELBO with its action "
            f"likelihood weighted {fp.model.action_weight:g}"
            f"{' (a deviation: the paper weights every term 1)' if fp.model.action_weight != 1 else ''}, latent-KL "
            f"weight {fp.model.kl_latent_weight:g}; PI restarts its integrator window at skill switches "
            f"in training as at deployment ({fp.model.window_reset_in_training}); kept epoch by validation "
            f"{'action term' if fp.train.select_by == 'action' else '-ELBO'}.",
            f"* Letters: one model for {', '.join(letters.letters)} conditioned on the letter, "
            f"{len(letters.seeds)} seeds per head, {letters.train.max_epochs} epochs, C = {letters.model.n_skills}, "
            f"W = {letters.model.integral_window}, latent dim {letters.model.latent_dim}; latent-KL weight "
            f"{letters.model.kl_latent_weight:g} and the letter decoded as a categorical (a deviation from the "
            f"paper's ELBO); observation-noise levels {list(letters.observation_levels)}, plant-noise "
            f"levels {list(letters.plant_levels)} (normalised units), {letters.n_rollouts} rollouts per "
            "letter and level.",
            "* Settings: `latentpi_lite.experiments.fetchpush_job.FetchPushSettings` and "
            "`latentpi_lite.experiments.fig2_job.Fig2Settings`; the measurements behind them: "
            "`docs/decisions.md`, 'Experiments'.", ""]


def _time_section(stage_runs: dict[str, dict], fetchpush_records: Sequence[dict]) -> list[str]:
    lines = ["## Where the time goes", ""]
    if stage_runs:
        lines += ["The last run of each stage (`figures/reproduce_run.provenance.json`):", "",
                  "| stage | wall time | jobs computed | jobs cached | profile | finished (UTC) | commit |",
                  "|---|---|---|---|---|---|---|"]
        for name, entry in stage_runs.items():
            commit = (entry.get("git_commit") or "")[:10]
            minutes = entry["wall_time_s"] / 60
            lines.append(f"| {name} | {entry['wall_time_s']:.0f} s ({minutes:.1f} min) | "
                         f"{'-' if entry.get('jobs_computed') is None else entry['jobs_computed']} | "
                         f"{'-' if entry.get('jobs_cached') is None else entry['jobs_cached']} | "
                         f"{entry.get('profile', '?')} | {entry.get('finished_utc', '?')} | {commit} |")
        lines.append("")
    else:
        lines += ["No `reproduce` run is on record in this figures folder.", ""]
    totals: dict[str, list[float]] = {}
    for record in fetchpush_records:
        result = record["result"]
        entry = totals.setdefault(record["job"]["method"], [0.0, 0.0, 0])
        entry[0] += result.get("train_wall_time_s", 0.0)
        entry[1] += result.get("eval_wall_time_s", 0.0)
        entry[2] += 1
    if totals:
        train = sum(t[0] for t in totals.values())
        evaluate = sum(t[1] for t in totals.values())
        lines += ["FetchPush job time (wall time inside each job's worker, summed over the distinct jobs):", "",
                  "| method | jobs | training | evaluation |", "|---|---|---|---|"]
        for method, (train_s, eval_s, n) in totals.items():
            lines.append(f"| {METHOD_LABELS[method]} | {n} | {train_s / 60:.1f} min | {eval_s / 60:.1f} min |")
        lines += ["", f"Training {train / 60:.1f} min, evaluation {evaluate / 60:.1f} min in all "
                  f"({100 * evaluate / max(train + evaluate, 1e-9):.0f} % evaluation: the MuJoCo simulator, "
                  "which runs at 0.84-0.86 of its raw `mj_step` rate; see `benchmarks/bench_fetchpush_eval.py`). "
                  "What would cut it: fewer noise levels or test episodes (fewer evaluation steps), or more "
                  "workers (`--jobs`, `--backend dask`): the jobs are independent.", ""]
    return lines


def render_report(claims: Sequence[ClaimResult], values: TableValues, stage_runs: dict[str, dict],
                  fetchpush_records: Sequence[dict], header: dict[str, Any], setup: Sequence[str] = ()) -> str:
    """The Markdown report; ``setup``: the lines of the "what our numbers come from" section."""
    lines = ["# latentpi reproduction report", "",
             f"Profile **{header['profile']}**, commit `{header['commit']}`, generated {header['date_utc']} "
             f"by `{header['command']}`. Every number below was measured by this repository's code; "
             "the paper's are from its tables.", "",
             "## The paper's claims", "",
             "| # | claim | verdict | comparisons reproduced / not / inconclusive |", "|---|---|---|---|"]
    for claim in claims:
        counts = claim.counts()
        lines.append(f"| {claim.number} | {claim.text} | **{claim.verdict}** | "
                     f"{counts['reproduced']} / {counts['not reproduced']} / {counts['inconclusive']} |")
    lines += ["", "A claim is reproduced only when every comparison it makes is; one comparison whose 95 % "
              "bootstrap interval lies on the wrong side makes it not reproduced; anything else is "
              f"inconclusive. \"On par\": within {ON_PAR_MARGIN_POINTS:g} points. "
              "P(A > B): the share of bootstrap replicates in which A's mean beats B's.", ""]
    for claim in claims:
        lines += [f"### Claim {claim.number}: {claim.verdict}", "", f"> {claim.text}", ""]
        if claim.note:
            lines += [claim.note, ""]
        digits = 3 if claim.number == 5 else 2
        lines += _comparison_table(claim.comparisons, digits) + [""]
        if claim.checks:
            check = combine_verdicts(c.verdict for c in claim.checks)
            lines += [f"Check in position space (not part of the verdict): **{check}** "
                      f"({sum(c.verdict == 'reproduced' for c in claim.checks)} of {len(claim.checks)} "
                      "comparisons reproduced).", ""]
            lines += _comparison_table(claim.checks, digits) + [""]
    lines += list(setup)
    lines += _cells_section(values)
    lines += _time_section(stage_runs, fetchpush_records)
    return "\n".join(lines) + "\n"


def _comparison_json(comparison: Comparison) -> dict[str, Any]:
    values = asdict(comparison) | {"statement": comparison.statement}
    return {name: None if isinstance(value, float) and not np.isfinite(value) else value
            for name, value in values.items()}                # NaN (fewer than 2 seeds) -> null


def claims_to_json(claims: Sequence[ClaimResult]) -> list[dict[str, Any]]:
    """The verdicts and every comparison, JSON-able (``report_claims.json``)."""
    return [{"number": c.number, "text": c.text, "verdict": c.verdict, "counts": c.counts(), "note": c.note,
             "comparisons": [_comparison_json(x) for x in c.comparisons],
             "checks": [_comparison_json(x) for x in c.checks]} for c in claims]


def judge_all(fetchpush_records: Sequence[dict], letter_records: Sequence[dict], fetchpush_settings
              ) -> tuple[list[ClaimResult], TableValues]:
    """The five claims judged from the two sweeps' records (nothing is run), and the table values."""
    from latentpi_lite.experiments import fig2_letters as exl

    values = fetchpush_table_values(fetchpush_records, fetchpush_settings)
    letter_results = exl.collect_fig2(list(letter_records))
    return fetchpush_claims(values) + [letter_claim(letter_results)], values


def write_report(fetchpush_records: Sequence[dict], letter_records: Sequence[dict], fetchpush_settings,
                 letter_settings, stage_runs: dict[str, dict], profile: str, command: str | None = None
                 ) -> list[Path]:
    """The ``report`` stage: ``report.md`` and ``report_claims.json`` (with provenance) in figures/.

    Receives what the other stages produced (their sweep records, the settings behind them, and
    ``stage_runs``: the last run of each stage, in run order) and runs nothing itself.
    """
    started = time.perf_counter()
    claims, values = judge_all(fetchpush_records, letter_records, fetchpush_settings)
    stage_runs = {name: entry for name, entry in stage_runs.items() if name != "report"}
    record = provenance.provenance_record(command=command)
    header = {"profile": profile, "commit": (record["git"].get("commit") or "unknown")[:12],
              "date_utc": record["date_utc"], "command": record["command"]}
    text = render_report(claims, values, stage_runs, fetchpush_records, header,
                         setup=_setup_section(fetchpush_settings, letter_settings))
    wall_time_s = time.perf_counter() - started
    written = []
    for name, content in (("report.md", text), ("report_claims.json", None)):
        path = config.figures_dir() / name
        if content is None:
            provenance.atomic_write_json(path, claims_to_json(claims))
        else:
            provenance.atomic_write_text(path, content)
        provenance.write_provenance(path, command=command, wall_time_s=wall_time_s,
                                    stages=stage_runs, on_par_margin_points=ON_PAR_MARGIN_POINTS)
        written.append(path)
    return written
