"""``figures/report.md``: a plain summary, the paper's claims judged, every table cell beside the paper's.

The claims are judged in :mod:`latentpi_lite.pipeline.verdicts` (comparisons of two methods in
one cell, a Welch interval of the difference whose coverage is measured, the claim rule of
:mod:`latentpi_lite.experiments.claim_rule` and its simulated error rates, the power of our seeds);
this module renders them. The report opens with a summary generated from the verdicts (what
reproduced, what did not, what our seeds are too few to tell, and how far each method is from
the paper at 100 % data), then each claim's comparisons, the setup, every cell, and where the
time went.

:func:`write_report` is the ``reproduce`` stage; it also writes ``report_claims.json`` (the
judged claims and every comparison, for notebooks and the README).
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite import provenance

from latentpi_lite.context import RunContext
from latentpi_lite.core import statistics
from latentpi_lite.core import intervals
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush import report_text as fetchpush_report_text
from latentpi_lite.experiments.letters import report_text as letters_report_text
from latentpi_lite.experiments.methods import LABELS as METHOD_LABELS  # "latent_pi" -> "latent PI", ...
from latentpi_lite.experiments import claim_rule
from latentpi_lite.pipeline.table_values import PooledContrast, TableValues, paper_mean, pooled_contrasts
from latentpi_lite.pipeline.verdicts import (
    ALPHA, CLAIM_VERDICTS, INTERVAL_CONFIDENCE, NOT_EVALUATED, NOT_RESOLVED, ON_PAR_MARGIN_POINTS, POWER, UNDERPOWERED, ClaimResult,
    Comparison, combine_verdicts, counts_by_opponent, judge_all)

COVERAGE_REPEATS = 2000
"""Simulated experiments per configuration behind the coverage the report prints (seeded; a few seconds)."""


# ------------------------------------------------------------------------------ rendering

def _fmt(value: float | None, digits: int = 2, sign: bool = False) -> str:
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{value:+.{digits}f}" if sign else f"{value:.{digits}f}"


def _seeds_cell(c: Comparison) -> str:
    """Seeds per arm that would detect the paper's gap, or why there is no such number."""
    if c.paper_diff is None:
        return "n/a (no paper number)"
    if c.claim_gap is None:
        return "n/a"                                   # fewer than 2 seeds: not judged
    if c.claim_gap <= 0:
        return "none (paper's own means outside the claim)"
    if c.seeds_to_resolve is None:
        return f"> {statistics.MAX_SEEDS_SEARCHED:,}"
    return f"{c.seeds_to_resolve:,}"


def _verdict_cell(c: Comparison) -> str:
    if c.verdict != c.interval_verdict:
        return f"{c.verdict} (interval: {c.interval_verdict})"
    return c.verdict


def _size_cell(c: Comparison) -> str:
    """Whether our interval excludes the paper's own difference ("yes (Holm)" where the claim's Holm step does too)."""
    if c.contradicts_paper_size is None:
        return "n/a"
    return "yes" if c.contradicts_paper_size else "no"


def _comparison_table(comparisons: Sequence[Comparison], digits: int = 2) -> list[str]:
    lines = ["| comparison | mean A | mean B | A − B [95 % CI] | paper's A − B | interval excludes the paper's size "
             "| smallest detectable A − B | seeds per arm for the paper's gap | P(A > B) | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for c in comparisons:
        lines.append(f"| {c.statement} | {_fmt(np.mean(c.a_values), digits)} | {_fmt(np.mean(c.b_values), digits)} "
                     f"| {_fmt(c.mean_diff, digits, sign=True)} [{_fmt(c.ci_low, digits)}, {_fmt(c.ci_high, digits)}] "
                     f"| {_fmt(c.paper_diff, digits, sign=True)} | {_size_cell(c)} | ± {_fmt(c.detectable_diff, digits)} "
                     f"| {_seeds_cell(c)} | {_fmt(c.prob_improvement)} | {_verdict_cell(c)} |")
    return lines


def _rate(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f} %"


def _claim_verdict_text(claim: ClaimResult) -> str:
    """``"not resolved (underpowered)"``, ``"reproduced"``, ..."""
    return f"{claim.verdict} ({claim.reason})" if claim.reason else claim.verdict


def _coverage_sentence(coverage: dict[int, dict]) -> str:
    """The interval method and its measured coverage, one sentence."""
    parts = ", ".join(f"{n} seeds {100 * entry['min']:.1f} % (mean {100 * entry['mean']:.1f} %)"
                      for n, entry in coverage.items())
    n_configs = next(iter(coverage.values()))["n_configurations"]
    return (f"Intervals: the {intervals.INTERVAL_DESCRIPTION}. Its measured coverage of the true difference "
            f"(nominal {100 * INTERVAL_CONFIDENCE:.0f} %; the lowest over {n_configs} simulated configurations "
            f"of success rates {intervals.COVERAGE_SUCCESS_PAIRS[0][0]:g}–0.97, seed stds "
            f"{min(intervals.COVERAGE_SEED_STDS):g}–{max(intervals.COVERAGE_SEED_STDS):g} points and "
            f"{intervals.COVERAGE_EPISODES} episodes per model, {COVERAGE_REPEATS:,} experiments each): {parts}.")


def _n_episodes(claims: Sequence[ClaimResult]) -> int | None:
    """The test episodes behind the success comparisons (their interval's binomial floor), None if none has one."""
    return next((c.n_episodes for claim in claims for c in claim.comparisons if c.n_episodes is not None), None)


def _pooled_section(pooled: Sequence[PooledContrast], coverage: dict[int, dict] | None) -> list[str]:
    """The pooled contrasts that open the summary, with the measured coverage of their interval."""
    if not pooled:
        return []
    lines = ["Pooled over the distinct cells of each pair of tables (the mean over strata of A − B, each pair of "
             "cells once; a model shared by two strata counted once), 95 % interval (Welch–Satterthwaite over "
             "the cells, success cells' variances floored at their episodes' binomial variance):", "",
             "| A − B | metric | tables | strata | ours [95 % CI] | paper's | interval excludes the paper's | "
             "P(A > B), mean over strata |", "|---|---|---|---|---|---|---|---|"]
    for c in pooled:
        lines.append(f"| {c.a_label} − {c.b_label} | {c.metric} | {c.tables} | {len(c.strata)} | "
                     f"{c.estimate:+.2f} [{c.ci_low:+.2f}, {c.ci_high:+.2f}] | {c.paper_estimate:+.2f} | "
                     f"{'yes' if c.contradicts_paper_size else 'no'} | {c.mean_prob_improvement:.2f} |")
    lines.append("")
    if coverage:
        parts = ", ".join(f"{n} seeds {100 * e['min']:.1f} % (mean {100 * e['mean']:.1f} %)" for n, e in coverage.items())
        lines += [f"Measured coverage of the pooled interval (nominal 95 %; the lowest over "
                  f"{next(iter(coverage.values()))['n_configurations']} simulated sets of "
                  f"{intervals.POOLED_STRATA} strata drawn from the comparisons' grid, success rates only): "
                  f"{parts}.", ""]
    return lines


def _opponent_table(claims: Sequence[ClaimResult]) -> list[str]:
    """Distinct comparisons (each counted once, however many claims read it) by pair of methods and metric."""
    rows = counts_by_opponent(claims)
    if not rows:
        return []
    order = ("reproduced", "not reproduced", UNDERPOWERED, "inconclusive")
    lines = ["Every distinct comparison once (a comparison read by two claims counts once), by pair and metric:", "",
             "| A | B | metric | comparisons | " + " / ".join(order) + " | interval excludes the paper's size |",
             "|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['a']} | {row['b']} | {row['metric']} | {row['n']} | "
                     + " / ".join(str(row[v]) for v in order) + f" | {row['contradicts_paper_size']} |")
    return lines + [""]


def _short(text: str) -> str:
    """A claim without its closing "(Table Ia)." reference: ``"Latent PI attains ... C=100"``."""
    return re.sub(r"\s*\([^()]*\)\.?$", "", text).rstrip(".")


def _claim_list(claims: Sequence[ClaimResult]) -> str:
    return "; ".join(f"{c.number} ({_short(c.text)})" for c in claims)


def _range(values: Sequence[float], digits: int = 1) -> str:
    low, high = min(values), max(values)
    return f"{low:.{digits}f}" if round(low, digits) == round(high, digits) else f"{low:.{digits}f}–{high:.{digits}f}"


def _underpowered_sentence(claims: Sequence[ClaimResult]) -> str:
    """What the underpowered comparisons (of every claim) have in common, in one paragraph; "" if none."""
    parts = [c for claim in claims for c in claim.comparisons if c.verdict == UNDERPOWERED]
    if not parts:
        return ""
    seeds = sorted({len(c.a_values) for c in parts} | {len(c.b_values) for c in parts})
    known = [c.seeds_to_resolve for c in parts if c.seeds_to_resolve is not None]
    needed = f"up to {max(known):,} seeds per arm" if known else ""
    if len(known) < len(parts):
        needed = ((needed + ", and more than " if needed else "more than ")
                  + f"{statistics.MAX_SEEDS_SEARCHED:,} for the smallest gaps")
    return (f"In {len(parts)} comparisons the paper's own gaps ({_range([c.claim_gap for c in parts])} points) are "
            f"below the smallest difference our {'/'.join(map(str, seeds))} seeds per arm can detect "
            f"({_range([c.detectable_diff for c in parts])} points at {100 * POWER:.0f} % power, two-sided "
            f"alpha = {ALPHA:g}, the interval's degrees of freedom; our pooled seed std "
            f"{_range([c.pooled_std for c in parts])} points). Resolving "
            f"them would take {needed}.")


def _distance_table(values: TableValues) -> list[str]:
    """Each method at 100 % data (Tables Ib, IIb: at the C the paper reports) beside the paper."""
    lines = ["| method | success %: ours | paper | ours − paper | robustness AUC %: ours | paper | ours − paper |",
             "|---|---|---|---|---|---|---|"]
    for cell in ef.table_cells("table_1b"):
        if cell.column != 1.0:
            continue
        row = [f"{cell.row}"]
        for table in ("table_1b", "table_2b"):
            ours = float(np.mean(values[table][(cell.method, 1.0)]))
            paper = paper_mean(table, cell.method, 1.0)
            row += [f"{ours:.1f}", f"{paper:.1f}", f"{ours - paper:+.1f}"]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _size_sentence(claims: Sequence[ClaimResult]) -> str:
    """The claims whose direction is not resolved but whose size (the paper's own gap) our intervals
    exclude: how many comparisons per interval, and how many after Holm's correction; "" if none."""
    sized = [c for c in claims if c.verdict == NOT_RESOLVED and any(x.contradicts_paper_size for x in c.comparisons)]
    if not sized:
        return ""

    def one(claim: ClaimResult) -> str:
        marginal = [x.statement for x in claim.comparisons if x.contradicts_paper_size]
        return (f"{claim.number}: our {100 * INTERVAL_CONFIDENCE:.0f} % interval excludes the paper's own difference in "
                f"{len(marginal)} of {len(claim.comparisons)} comparisons ({', '.join(marginal)}); "
                f"{len(claim.size_contradicted)} after Holm's correction over the claim's comparisons")

    return ("- **Direction not resolved, but the paper's size excluded**: " + "; ".join(one(c) for c in sized) + ".")


def _summary_section(claims: Sequence[ClaimResult], values: TableValues,
                     coverage: dict[int, dict] | None = None, pooled_coverage: dict[int, dict] | None = None
                     ) -> list[str]:
    """The plain summary: the pooled contrasts, which claims reproduced and which did not, and the
    distance to the paper."""
    groups = {verdict: [c for c in claims if c.verdict == verdict] for verdict in (*CLAIM_VERDICTS, NOT_EVALUATED)}
    power = _underpowered_sentence(claims)
    lines = ["## Summary", ""]
    lines += _pooled_section(pooled_contrasts(values, _n_episodes(claims)), pooled_coverage)
    lines += [f"Of the {len(claims)} claims (the paper's five and its abstract's disturbance claim):", "",
              f"- **Reproduced**: {_claim_list(groups['reproduced']) or 'none'}.",
              f"- **Not reproduced**: {_claim_list(groups['not reproduced']) or 'none'}."]
    unresolved = groups[NOT_RESOLVED]
    underpowered = [c for c in unresolved if c.reason == UNDERPOWERED]
    if underpowered:
        lines.append(f"- **Not resolved, underpowered** (too few seeds to tell): {_claim_list(underpowered)}. {power}")
    elif power:
        lines.append(f"- **Underpowered comparisons**: {power}")
    other = [c for c in unresolved if c.reason != UNDERPOWERED]
    if other:
        lines.append(f"- **Not resolved** (our intervals straddle the claim's boundaries): {_claim_list(other)}.")
    if _size_sentence(claims):
        lines.append(_size_sentence(claims))
    for claim in groups[NOT_EVALUATED]:
        lines.append(f"- **Not evaluated**: {claim.number} ({_short(claim.text)}): {claim.note}")
    lines += ["", "How far each method is from the paper at 100 % of the data (Tables Ib and IIb, each method "
              "at the C the paper reports; our mean over seeds, in points):", ""]
    lines += _distance_table(values) + [""]
    if coverage:
        lines += [_coverage_sentence(coverage), ""]
    return lines


def _cells_section(values: TableValues) -> list[str]:
    lines = ["## Every cell: the paper's value and ours", "",
             "Ours: mean ± sample std over model seeds, and the 95 % bootstrap interval of our mean. "
             "\"in CI\": the paper's mean lies inside that interval.", ""]
    for table in layout.TABLES:
        lines += [f"### {layout.TABLE_SPECS[table]['title']}", "",
                  "| method | column | paper | ours | ours − paper | our 95 % CI | in CI |", "|---|---|---|---|---|---|---|"]
        for cell in ef.table_cells(table):
            ours = values[table][(cell.method, cell.column)]
            paper_value, paper_std = ef.PAPER_VALUES[table][(cell.row, cell.method)][cell.column]
            label = ef.column_label(table, cell.column)
            if len(ours) >= 2:
                ci = statistics.bootstrap_ci(ours)
                interval = f"[{ci['ci_low']:.2f}, {ci['ci_high']:.2f}]"
                inside = "yes" if ci["ci_low"] <= paper_value <= ci["ci_high"] else "no"
            else:
                interval, inside = "n/a", "n/a"
            lines.append(f"| {cell.row} | {label} | {paper_value:.2f} ± {paper_std:.2f} | "
                         f"{statistics.format_mean_std(ours)} | {ours.mean() - paper_value:+.2f} | {interval} | {inside} |")
        lines.append("")
    return lines


def _setup_section(fp, letters) -> list[str]:
    """What the numbers come from: each experiment's own setup text
    (:mod:`latentpi_lite.experiments.fetchpush.report_text`, :mod:`latentpi_lite.experiments.letters.report_text`;
    ``fp``: FetchPush's settings, ``letters``: Fig. 2's)."""
    return ["## What our numbers come from", "", fetchpush_report_text.setup_text(fp),
            letters_report_text.setup_text(letters), fetchpush_report_text.history_text(),
            fetchpush_report_text.settings_text(), ""]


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


def _how_to_read() -> list[str]:
    level = claim_rule.LEVEL
    return ["How to read a comparison: A − B is the difference of the two methods' means over model seeds, "
            f"with its {100 * INTERVAL_CONFIDENCE:.0f} % interval ({intervals.INTERVAL_DESCRIPTION}; its coverage, "
            "measured by simulation, is in the summary). A comparison is **reproduced** when the whole interval lies "
            "where the claim says, **not reproduced** when it lies wholly on the other side, **inconclusive** when it "
            "straddles the boundary, and **underpowered** when the interval did not confirm the claim and the paper's "
            "own gap in that cell is smaller than the smallest difference our seeds could detect (two-sided t-test "
            f"with the interval's min(n_a, n_b) − 1 degrees of freedom, {100 * POWER:.0f} % power, alpha = {ALPHA:g}, "
            "from the pooled seed std): \"seeds per arm\" is "
            "how many seeds of each method would detect the paper's gap. For an \"on par\" claim the gap is how far "
            "the paper's difference lies inside the on-par band. \"Interval excludes the paper's size\": the paper's "
            "own A − B lies outside our interval, whatever the direction says. "
            f"A claim is **reproduced** when every one of its comparisons holds at one-sided level {level:g} (an "
            "intersection–union test: that is, every interval lies inside the claim), **not reproduced** when Holm's "
            f"step-down procedure over the one-sided p-values against the claim finds at least one comparison "
            f"contradicted at family-wise level {level:g}, and **not resolved** otherwise (\"underpowered\" where one "
            "of its comparisons is). Beside each claim: how often this rule, simulated with our seed counts and "
            "per-cell seed stds, calls it reproduced when all methods are equal (on-par comparisons on the edge of "
            "their band), not reproduced when the paper's means are the true ones, and reproduced then (its power). "
            f"\"On par\": within {ON_PAR_MARGIN_POINTS:g} points. P(A > B): the probability of improvement, the "
            "chance that a seed of A scores above a seed of B (Mann–Whitney U / (n·m), ties count ½; rliable's "
            "definition; with 3 seeds per arm no rank test reaches two-sided p < 0.05, so read it as a description).",
            ""]


def render_report(claims: Sequence[ClaimResult], values: TableValues, stage_runs: dict[str, dict],
                  fetchpush_records: Sequence[dict], header: dict[str, Any], setup: Sequence[str] = (),
                  coverage: dict[int, dict] | None = None, pooled_coverage: dict[int, dict] | None = None) -> str:
    """The Markdown report; ``setup``: the lines of the "what our numbers come from" section;
    ``coverage``: :func:`~latentpi_lite.core.intervals.coverage_summary` of the verdicts' interval
    (None: measured here, :data:`COVERAGE_REPEATS` experiments per configuration, seeded);
    ``pooled_coverage``: :func:`~latentpi_lite.core.intervals.pooled_coverage_summary` (None: measured here)."""
    if coverage is None:
        coverage = intervals.coverage_summary(n_repeats=COVERAGE_REPEATS)
    if pooled_coverage is None:
        pooled_coverage = intervals.pooled_coverage_summary(n_repeats=COVERAGE_REPEATS)
    lines = ["# latentpi reproduction report", "",
             f"Profile **{header['profile']}**, commit `{header['commit']}`, generated {header['date_utc']} "
             f"by `{header['command']}`. Every number below was measured by this repository's code; "
             "the paper's are from its tables.", ""]
    lines += _summary_section(claims, values, coverage, pooled_coverage)
    lines += ["## The claims", "",
              "| # | claim | verdict | comparisons: reproduced / not reproduced / underpowered / inconclusive "
              "| false reproduced if all equal | false not reproduced if the paper is true | power if the paper is true |",
              "|---|---|---|---|---|---|---|"]
    for claim in claims:
        counts = claim.counts()
        tally = ("–" if claim.verdict == NOT_EVALUATED else
                 " / ".join(str(counts[v]) for v in ("reproduced", "not reproduced", "underpowered", "inconclusive")))
        lines.append(f"| {claim.number} | {claim.text} | **{_claim_verdict_text(claim)}** | {tally} "
                     f"| {_rate(claim.false_reproduced_rate_if_equal)} "
                     f"| {_rate(claim.false_not_reproduced_rate_if_paper_true)} | {_rate(claim.power_if_paper_true)} |")
    lines += [""] + _opponent_table(claims) + _how_to_read()
    for claim in claims:
        lines += [f"### Claim {claim.number}: {_claim_verdict_text(claim)}", "", f"> {claim.text}", ""]
        if claim.verdict == NOT_EVALUATED:
            lines += [f"Not evaluated: {claim.note}", ""]
            continue
        if claim.note:
            lines += [claim.note, ""]
        most, unbounded = claim.seeds_to_resolve()
        if claim.verdict != "reproduced" and (most is not None or unbounded):
            lines += [f"Seeds per arm that would detect the paper's gap in every comparison not yet reproduced "
                      f"(each at {100 * POWER:.0f} % power): "
                      f"{f'more than {statistics.MAX_SEEDS_SEARCHED:,}' if unbounded else f'{most:,}'}.", ""]
        if claim.size_contradicted:
            lines += [f"Our intervals exclude the paper's own difference (Holm, two-sided, family-wise "
                      f"{2 * claim_rule.LEVEL:g}) in: {'; '.join(claim.size_contradicted)}.", ""]
        digits = 3 if claim.number == 5 else 2
        lines += _comparison_table(claim.comparisons, digits) + [""]
        if claim.checks:
            check = combine_verdicts(claim.checks)
            lines += [f"{claim.checks_title or 'Checks'} (not part of the verdict): **{check}** "
                      f"({sum(c.verdict == 'reproduced' for c in claim.checks)} of {len(claim.checks)} "
                      "comparisons reproduced).", ""]
            lines += _comparison_table(claim.checks, digits) + [""]
    lines += list(setup)
    lines += _cells_section(values)
    lines += _time_section(stage_runs, fetchpush_records)
    return "\n".join(lines) + "\n"


def _comparison_json(comparison: Comparison) -> dict[str, Any]:
    values = asdict(comparison) | {"statement": comparison.statement}
    return {name: None if isinstance(value, float) and not np.isfinite(value)
            else list(value) if isinstance(value, tuple) else value
            for name, value in values.items()}                # NaN (fewer than 2 seeds) -> null; cells as lists


def claims_to_json(claims: Sequence[ClaimResult]) -> list[dict[str, Any]]:
    """The judged claims and every comparison, JSON-able (``report_claims.json``).

    A claim :data:`NOT_EVALUATED` (no records) is left out: it has no verdict; ``report.md`` names it.
    """
    return [{"number": c.number, "text": c.text, "verdict": c.verdict, "reason": c.reason, "counts": c.counts(),
             "note": c.note, "interval_method": intervals.INTERVAL_METHOD,
             "false_reproduced_rate_if_equal": c.false_reproduced_rate_if_equal,
             "false_not_reproduced_rate_if_paper_true": c.false_not_reproduced_rate_if_paper_true,
             "power_if_paper_true": c.power_if_paper_true, "size_contradicted": list(c.size_contradicted),
             "comparisons": [_comparison_json(x) for x in c.comparisons],
             "checks": [_comparison_json(x) for x in c.checks]} for c in claims if c.verdict != NOT_EVALUATED]


def write_report(fetchpush_records: Sequence[dict], letter_records: Sequence[dict], fetchpush_settings,
                 letter_settings, stage_runs: dict[str, dict], ctx: RunContext,
                 disturbance_records: Sequence[dict] = ()) -> list[Path]:
    """The ``report`` stage: ``report.md`` and ``report_claims.json`` (with provenance) in ``ctx.figures_dir``.

    Receives what the other stages produced (their sweep records, the settings behind them, and
    ``stage_runs``: the last run of each stage, in run order) and runs nothing itself. Claim 6
    reads the records (in ``fetchpush_records`` or ``disturbance_records``) that carry a
    disturbance evaluation; without any it is reported as not evaluated.
    """
    started = time.perf_counter()
    claims, values = judge_all(fetchpush_records, letter_records, fetchpush_settings, disturbance_records)
    stage_runs = {name: entry for name, entry in stage_runs.items() if name != "report"}
    record = provenance.provenance_record(**ctx.provenance_args())
    header = {"profile": ctx.profile, "commit": (record["git"].get("commit") or "unknown")[:12],
              "date_utc": record["date_utc"], "command": record["command"]}
    text = render_report(claims, values, stage_runs, fetchpush_records, header,
                         setup=_setup_section(fetchpush_settings, letter_settings))
    wall_time_s = time.perf_counter() - started
    written = []
    for name, content in (("report.md", text), ("report_claims.json", None)):
        path = ctx.figures_dir / name
        if content is None:
            provenance.atomic_write_json(path, claims_to_json(claims))
        else:
            provenance.atomic_write_text(path, content)
        provenance.write_provenance(path, **ctx.provenance_args(), wall_time_s=wall_time_s,
                                    stages=stage_runs, on_par_margin_points=ON_PAR_MARGIN_POINTS,
                                    power=POWER, alpha=ALPHA)
        written.append(path)
    return written
