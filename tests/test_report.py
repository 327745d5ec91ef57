"""The report: verdict rules, each claim's comparisons on made-up per-seed values, rendering."""

import json
import os

import numpy as np
import pytest

import functools

from latentpi_lite import context
from latentpi_lite.core import statistics
from latentpi_lite.core import intervals
from latentpi_lite.pipeline import report, table_values, verdicts
from latentpi_lite.experiments import claim_rule
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.letters import stats as letters_stats
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job


def test_claim_texts_are_the_papers_and_the_abstracts():
    assert len(verdicts.CLAIM_TEXTS) == 6
    assert verdicts.CLAIM_TEXTS[0] == "Latent PI attains the best success rate at C=20 and C=100 (Table Ia)."
    assert "Fig. 2" in verdicts.CLAIM_TEXTS[4] and "plant noise" in verdicts.CLAIM_TEXTS[4]
    assert verdicts.CLAIM_TEXTS[5].startswith("Latent PI rejects slowly varying disturbances better than latent P")


def _p(holds, contradicts):
    return {"p_holds": holds, "p_contradicts": contradicts}


def test_combine_verdicts_is_the_claim_rule_on_the_comparisons_p_values():
    # Intersection-union: reproduced only when every comparison holds at one-sided 0.025.
    assert verdicts.combine_verdicts([_p(0.01, 0.99), _p(0.02, 0.98)]) == "reproduced"
    assert verdicts.combine_verdicts([_p(0.01, 0.99), _p(0.03, 0.97)]) == "not resolved"
    # Holm over 3 comparisons: the smallest p against the claim must be <= 0.025 / 3.
    assert verdicts.combine_verdicts([_p(0.5, 0.5), _p(0.9, 0.02), _p(0.5, 0.5)]) == "not resolved"
    assert verdicts.combine_verdicts([_p(0.5, 0.5), _p(0.99, 0.008), _p(0.5, 0.5)]) == "not reproduced"
    assert verdicts.combine_verdicts([_p(0.99, 0.02)]) == "not reproduced"      # one comparison: its interval
    assert claim_rule.CLAIM_VERDICTS == ("reproduced", "not reproduced", "not resolved")
    with pytest.raises(ValueError, match="at least one"):
        verdicts.combine_verdicts([])
    with pytest.raises(ValueError, match="p_holds"):
        verdicts.combine_verdicts([{"verdict": "reproduced"}])            # a file judged before the claim rule


@pytest.mark.parametrize("a, b, direction, verdict", [
    ([80, 81, 82, 83, 84], [70, 71, 72, 73, 74], "greater", "reproduced"),
    ([70, 71, 72, 73, 74], [80, 81, 82, 83, 84], "greater", "not reproduced"),
    ([70, 80, 75, 72, 78], [74, 76, 79, 71, 73], "greater", "inconclusive"),
    ([75, 76, 75, 76, 75], [75, 75, 76, 76, 75], "equal_or_less", "reproduced"),   # within the margin
    ([80, 81, 82, 83, 84], [70, 71, 72, 73, 74], "equal_or_less", "not reproduced"),
    ([80], [70, 71], "greater", "inconclusive"),                                   # one seed: no CI
])
def test_a_comparison_judges_the_bootstrap_interval(a, b, direction, verdict):
    comparison = verdicts.Comparison("Table Ia, C = 20", "latent PI", "latent P", direction,
                                   verdicts.ON_PAR_MARGIN_POINTS, a, b).judge()
    assert comparison.verdict == verdict
    if len(a) >= 2:
        assert comparison.mean_diff == pytest.approx(np.mean(a) - np.mean(b))
        assert comparison.ci_low <= comparison.mean_diff <= comparison.ci_high
        assert 0.0 <= comparison.prob_improvement <= 1.0
        assert comparison.interval_verdict == comparison.verdict      # no paper number: no power override
    else:
        assert np.isnan(comparison.mean_diff)


def test_a_gap_smaller_than_our_seeds_detect_is_underpowered_not_not_reproduced():
    noisy_p = [40.0, 62.0, 45.0, 58.0, 39.0]
    far_pi = [5.0, 20.0, 10.0, 22.0, 12.0]                                              # PI 35 below P
    reversed_ = verdicts.Comparison("Table Ia, C = 20", "latent PI", "latent P", "greater", 0.0,
                                  far_pi, noisy_p, paper_diff=2.8).judge()
    assert reversed_.interval_verdict == reversed_.verdict == "not reproduced"   # a detected reversal stays
    assert reversed_.contradicts_paper_size                                      # and the paper's +2.8 is excluded
    noisy_pi = [20.0, 45.0, 30.0, 50.0, 31.0]                                    # PI 13.6 below P
    wide = verdicts.Comparison("Table Ia, C = 20", "latent PI", "latent P", "greater", 0.0,
                             noisy_pi, noisy_p, paper_diff=2.8).judge()
    assert wide.interval_verdict == "inconclusive"          # Welch with min(n) - 1 df: [-29.4, +2.2] straddles 0
    noisy_pi = [38.0, 60.0, 30.0, 50.0, 44.0]                                     # PI 4.4 below P: straddles 0
    comparison = verdicts.Comparison("Table Ia, C = 20", "latent PI", "latent P", "greater", 0.0,
                                   noisy_pi, noisy_p, paper_diff=2.8).judge()
    assert comparison.interval_verdict == "inconclusive"
    assert comparison.verdict == "underpowered"
    assert comparison.claim_gap == pytest.approx(2.8)
    assert comparison.pooled_std == pytest.approx(statistics.pooled_std(noisy_pi, noisy_p))
    assert comparison.detectable_diff == pytest.approx(statistics.detectable_difference(5, 5, comparison.pooled_std, df_rule="hsu"))
    assert comparison.detectable_diff > 2.8
    assert comparison.seeds_to_resolve == statistics.seeds_to_detect(2.8, comparison.pooled_std, df_rule="hsu") > 100
    assert comparison.prob_improvement == pytest.approx(statistics.probability_of_improvement(noisy_pi, noisy_p))
    # A gap our seeds can detect keeps the interval's verdict; so does a paper whose own means miss the claim.
    detectable = verdicts.Comparison("Table Ia, C = 20", "latent PI", "latent P", "greater", 0.0,
                                   noisy_pi, noisy_p, paper_diff=40.0).judge()
    assert detectable.verdict == "inconclusive" and detectable.seeds_to_resolve < 5
    outside = verdicts.Comparison("Table Ia, C = 5", "latent PI", "latent P", "equal_or_less", 2.0,
                                noisy_p, noisy_pi, paper_diff=2.6).judge()
    assert outside.claim_gap == pytest.approx(-0.6) and outside.seeds_to_resolve is None
    assert outside.verdict == outside.interval_verdict == "inconclusive"          # not "underpowered"
    claim = verdicts.decide_claim(1, "text", [comparison, reversed_])
    assert claim.verdict == "not reproduced" and claim.counts()["underpowered"] == 1
    assert reversed_.holm_contradicts and not comparison.holm_contradicts
    assert claim.seeds_to_resolve() == (max(comparison.seeds_to_resolve, reversed_.seeds_to_resolve), False)
    unresolved = verdicts.decide_claim(1, "text", [comparison, detectable])
    assert unresolved.verdict == "not resolved" and unresolved.reason == "underpowered"


def test_statements_are_plain_words():
    def statement(direction, margin):
        return verdicts.Comparison("Table Ia, C = 5", "latent PI", "latent P", direction, margin, [1, 2], [1, 2]).statement
    assert statement("equal_or_less", 2.0) == \
        "Table Ia, C = 5: latent PI on par with or lower than latent P (at most 2 points higher)"
    assert statement("equal_or_greater", 2.0) == \
        "Table Ia, C = 5: latent PI on par with or higher than latent P (at most 2 points lower)"
    assert statement("greater", 0.0) == "Table Ia, C = 5: latent PI higher than latent P"
    assert statement("less", 1.0) == "Table Ia, C = 5: latent PI lower than latent P by more than 1 points"
    assert statement("equal", 2.0) == "Table Ia, C = 5: latent PI on par with latent P (within 2 points)"


def paper_like_values(shift_pi: float = 0.0, seed: int = 0) -> table_values.TableValues:
    """Five seeds per cell around the paper's means (std 0.3), latent PI shifted by ``shift_pi``."""
    rng = np.random.default_rng(seed)
    values = {}
    for table in layout.TABLES:
        values[table] = {}
        for cell in ef.table_cells(table):
            mean = ef.PAPER_VALUES[table][(cell.row, cell.method)][cell.column][0]
            mean += shift_pi if cell.method == "latent_pi" else 0.0
            values[table][(cell.method, cell.column)] = mean + 0.3 * rng.standard_normal(5)
    return values


def test_the_papers_own_means_reproduce_claim_1_and_a_lower_pi_does_not():
    claims = verdicts.fetchpush_claims(paper_like_values(), n_repeats=500)
    assert [c.number for c in claims] == [1, 2, 3, 4]
    # The paper's means: PI beats P and MDN by >= 2.8 points at C = 20 and 100.
    assert claims[0].verdict == "reproduced" and len(claims[0].comparisons) == 4
    # At C = 5 PI is 2.6 points above P's 74.4: not "on par or below" within 2 points. Its own interval
    # says so, but 0.6 points over 0.3-point seeds is not enough once Holm corrects for claim 2's 4 comparisons.
    at_5 = claims[1].comparisons[0]
    assert at_5.statement.startswith("Table Ia, C = 5: latent PI on par with or lower than latent P")
    assert at_5.verdict == "not reproduced" and not at_5.holm_contradicts
    assert claims[1].verdict == "not resolved"
    lowered = verdicts.fetchpush_claims(paper_like_values(shift_pi=-20.0), n_repeats=500)
    assert lowered[0].verdict == "not reproduced" and lowered[0].counts()["not reproduced"] == 4
    assert lowered[1].verdict == "reproduced"
    # Claim 3: 9 comparisons per table at 50-100 % and "P > PI" at 25 %, on Ib and IIb.
    assert len(lowered[2].comparisons) == 20
    statements = [c.statement for c in lowered[2].comparisons]
    assert "Table Ib, 25 % data: latent P higher than latent PI" in statements
    assert "Table IIb, 100 % data: latent PI higher than BC" in statements
    assert len(lowered[3].comparisons) == 8
    # Every FetchPush comparison carries the paper's own difference in its cell.
    first = claims[0].comparisons[0]
    assert first.statement == "Table Ia, C = 20: latent PI higher than latent P"
    assert first.paper_diff == pytest.approx(87.2 - 84.4)
    assert all(c.paper_diff is not None for claim in claims for c in claim.comparisons)


def test_noisy_seeds_turn_the_papers_small_gaps_into_underpowered_comparisons():
    rng = np.random.default_rng(1)
    values = paper_like_values()
    for table in values:
        for cell in values[table]:
            values[table][cell] = values[table][cell] + 15.0 * rng.standard_normal(5)   # seed std ~15 points
    claim1 = verdicts.fetchpush_claims(values)[0]
    pi_vs_p = claim1.comparisons[0]                       # the paper's gap: 2.8 points
    assert pi_vs_p.detectable_diff > 15.0 > pi_vs_p.claim_gap
    assert pi_vs_p.verdict == "underpowered" and pi_vs_p.seeds_to_resolve > 50
    assert claim1.verdict in ("not resolved", "not reproduced")


def fake_fig2_results(pi_offset: float) -> "letters_stats.Fig2Results":
    rng = np.random.default_rng(3)
    levels = {"observation": np.array([0.0, 0.01, 0.1]), "plant": np.array([0.0, 0.02, 0.1])}
    curves = {}
    for space in letters_job.SPACES:
        for letter in ("a", "m"):
            for kind in letters_settings.NOISE_KINDS:
                base = 1.0 + np.arange(3)[None, :, None] + 0.01 * rng.standard_normal((3, 3, 6))
                curves[(space, letter, kind, "latent_p")] = base
                curves[(space, letter, kind, "latent_pi")] = base + pi_offset
    return letters_stats.Fig2Results(letters=("a", "m"), methods=("latent_pi", "latent_p"), levels=levels,
                           seeds={"latent_pi": (0, 1, 2), "latent_p": (0, 1, 2)}, curves=curves, examples={})


def test_letter_claim_compares_every_noisy_level_in_latent_space_with_a_position_check():
    closer = verdicts.letter_claim(fake_fig2_results(pi_offset=-0.5))
    assert closer.verdict == "reproduced"
    assert len(closer.comparisons) == 2 * 2 * 2                      # letters x kinds x levels > 0
    assert all("latent" in c.source for c in closer.comparisons)
    assert len(closer.checks) == 8 and all("position" in c.source for c in closer.checks)
    assert verdicts.letter_claim(fake_fig2_results(pi_offset=+0.5)).verdict == "not reproduced"


def disturbance_records(pi_shift: float = 10.0, seeds=range(5)) -> list[dict]:
    """Fake FetchPush records of latent PI and P at C = 20, 100 % data, with a disturbance evaluation."""
    rng = np.random.default_rng(4)
    records = []
    for method, shift in (("latent_pi", pi_shift), ("latent_p", 0.0)):
        for seed in seeds:
            rates = {kind: np.clip(50 + shift + 3 * rng.standard_normal(3), 0, 100).tolist()
                     for kind in verdicts.DISTURBANCE_KINDS}
            records.append({"key": f"{method}-{seed}", "job": {"method": method, "n_skills": 20, "data_fraction": 1.0,
                                                                "seed": seed},
                            "result": {"success_percent": 50.0, "disturbance_success_percent": rates,
                                       "disturbance_levels": {kind: [0.0, 0.5, 1.0] for kind in rates}}})
    return records


def test_the_disturbance_claim_is_not_evaluated_without_table_iii_records():
    plain = [{"key": "k", "job": {"method": "latent_pi", "n_skills": 20, "data_fraction": 1.0, "seed": 0},
              "result": {"success_percent": 40.0}}]
    empty = [{**r, "result": {"disturbance_levels": {}, "disturbance_success_percent": {}}} for r in disturbance_records()]
    for records in ([], plain, empty, disturbance_records()[:5]):      # nothing, no keys, no grid ({}), PI only
        claim = verdicts.disturbance_claim(records)
        assert claim.number == 6 and claim.verdict == verdicts.NOT_EVALUATED and claim.comparisons == []
        assert claim.note.startswith("no Table III records")


def test_the_disturbance_claim_compares_the_mean_over_kinds_and_levels_per_seed():
    records = disturbance_records(pi_shift=10.0)
    other = [{"key": f"x{i}", "job": job, "result": records[0]["result"]} for i, job in enumerate([
        {"method": "latent_pi", "n_skills": 5, "data_fraction": 1.0, "seed": 9},      # another C
        {"method": "latent_p", "n_skills": 20, "data_fraction": 0.5, "seed": 9},      # another data fraction
        {"method": "mdn", "n_skills": 20, "data_fraction": 1.0, "seed": 9}])]          # another method
    claim = verdicts.disturbance_claim(records + other + records[:2])                   # a record listed twice counts once
    assert claim.verdict == "reproduced" and len(claim.comparisons) == 1 and len(claim.checks) == 3
    main = claim.comparisons[0]
    expected_pi = [np.mean([rate for rates in r["result"]["disturbance_success_percent"].values() for rate in rates])
                   for r in records[:5]]
    np.testing.assert_allclose(main.a_values, expected_pi, rtol=1e-12)
    assert len(main.b_values) == 5 and main.paper_diff is None and main.verdict == main.interval_verdict
    assert main.statement.endswith("latent PI higher than latent P")
    assert verdicts.disturbance_claim(disturbance_records(pi_shift=-10.0)).verdict == "not reproduced"


def test_the_disturbance_claim_rejects_inconsistent_records():
    twice = disturbance_records()
    twice.append(dict(twice[0], key="another-key"))
    with pytest.raises(ValueError, match="two disturbance records for latent_pi seed 0"):
        verdicts.disturbance_claim(twice)
    short = disturbance_records()
    short[1] = {**short[1], "result": {"disturbance_success_percent": {"actuation_bias": [50.0]}}}
    with pytest.raises(ValueError, match="differ from"):
        verdicts.disturbance_claim(short)
    bad = disturbance_records()
    bad[0]["result"]["disturbance_success_percent"]["sensor_offset"] = [50.0, 120.0, 40.0]
    with pytest.raises(ValueError, match=r"latent_pi-0.*\[0, 100\]"):
        verdicts.disturbance_claim(bad)
    mismatched = disturbance_records()
    mismatched[0]["result"]["disturbance_levels"]["sensor_offset"] = [0.0, 1.0]
    with pytest.raises(ValueError, match="3 success rates for 2"):
        verdicts.disturbance_claim(mismatched)


def render(claims, values):
    records = [{"job": {"method": "latent_pi"}, "result": {"train_wall_time_s": 30.0, "eval_wall_time_s": 90.0}}]
    stages = {"table_1a": {"wall_time_s": 600.0, "jobs_computed": 60, "jobs_cached": 0, "profile": "full",
                           "finished_utc": "2026-12-13T00:00:00", "git_commit": "abcdef1234567"}}
    header = {"profile": "full", "commit": "abcdef123456", "date_utc": "2026-12-13", "command": "cmd"}
    setup = report._setup_section(fs.sweep_settings("full"), letters_settings.fig2_settings("full"))
    return report.render_report(claims, values, stages, records, header, setup, coverage=small_coverage(),
                                pooled_coverage=small_pooled_coverage())


@functools.cache
def small_coverage():
    """The verdicts' interval's coverage on few simulated experiments (the report's own uses more)."""
    return intervals.coverage_summary(n_repeats=100)


@functools.cache
def small_pooled_coverage():
    return intervals.pooled_coverage_summary(n_repeats=100)


def test_rendered_report_holds_every_cell_every_claim_and_the_stage_times():
    values = paper_like_values(shift_pi=-20.0)
    claims = (verdicts.fetchpush_claims(values) + [verdicts.letter_claim(fake_fig2_results(-0.5))]
              + [verdicts.disturbance_claim([])])
    text = render(claims, values)
    full = fs.sweep_settings("full")
    assert f"{full.data.n_train_demos} scripted-expert demonstrations" in text and "W = 3" in text
    assert "Adam updates per method: BC 8000, MDN 8000, latent P 6000, latent PI 6000 by the training " \
           "study's budget rule" in text
    for number, claim in enumerate(claims, start=1):
        assert f"### Claim {number}: {claim.verdict}" in text
    assert "### Claim 6: not evaluated" in text and "Not evaluated: no Table III records" in text
    for table in layout.TABLES:
        for cell in ef.table_cells(table):
            paper_mean, paper_std = ef.PAPER_VALUES[table][(cell.row, cell.method)][cell.column]
            assert f"| {cell.row} |" in text and f"{paper_mean:.2f} ± {paper_std:.2f}" in text
    assert "| table_1a | 600 s (10.0 min) | 60 | 0 | full |" in text
    assert "Training 0.5 min, evaluation 1.5 min in all (75 % evaluation" in text
    assert "<=" not in text and "(on par or below)" not in text                    # plain words only
    assert "Mann–Whitney U / (n·m)" in text
    as_json = report.claims_to_json(claims)
    assert json.loads(json.dumps(as_json, allow_nan=False)) == as_json
    assert [c["number"] for c in as_json] == [1, 2, 3, 4, 5]                       # claim 6 has no verdict yet
    assert all(c["verdict"] in claim_rule.CLAIM_VERDICTS for c in as_json)
    assert all(c["verdict"] == verdicts.combine_verdicts(c["comparisons"]) for c in as_json)   # as notebook 07 checks
    assert {"prob_improvement", "detectable_diff", "paper_diff", "seeds_to_resolve", "interval_verdict",
            "contradicts_paper_size", "p_holds", "p_contradicts", "se", "df"} <= set(as_json[0]["comparisons"][0])
    for claim in as_json[:4]:
        for name in ("false_reproduced_rate_if_equal", "false_not_reproduced_rate_if_paper_true",
                     "power_if_paper_true"):
            assert 0.0 <= claim[name] <= 1.0
            assert f"{100 * claim[name]:.1f} %" in text
    assert as_json[4]["power_if_paper_true"] is None                               # letters: no paper numbers
    assert "Its measured coverage of the true difference" in text
    assert "| A | B | metric | comparisons |" in text
    summary = text[text.index("## Summary"):text.index("Of the 6 claims")]        # the pooled contrasts open it
    for pair in ("latent PI − latent P | success | Tables Ia and Ib | 7", "latent PI − MDN | success | Tables Ia and Ib | 8",
                 "latent PI − latent P | robustness AUC | Tables IIa and IIb | 7",
                 "latent PI − MDN | robustness AUC | Tables IIa and IIb | 8"):
        assert f"| {pair} |" in summary
    assert "Measured coverage of the pooled interval" in summary


def test_the_report_opens_with_a_summary_generated_from_the_verdicts():
    values = paper_like_values(shift_pi=-20.0)
    claims = (verdicts.fetchpush_claims(values) + [verdicts.letter_claim(fake_fig2_results(-0.5))]
              + [verdicts.disturbance_claim(disturbance_records())])
    text = render(claims, values)
    summary = text[text.index("## Summary"):text.index("## The claims")]
    assert text.index("## Summary") < text.index("## The claims") < text.index("### Claim 1")
    # Shifted 20 points down, PI loses claim 1; it wins claim 2 ("on par or below"), 5 and 6.
    assert "- **Not reproduced**: 1 (Latent PI attains the best success rate at C=20 and C=100)" in summary
    reproduced = next(line for line in summary.splitlines() if line.startswith("- **Reproduced**"))
    assert all(f"{n} (" in reproduced for n in (2, 5, 6))
    # Each method at 100 % data beside the paper: latent PI 20 points below on success and AUC.
    pi_success = float(np.mean(values["table_1b"][("latent_pi", 1.0)]))
    pi_auc = float(np.mean(values["table_2b"][("latent_pi", 1.0)]))
    assert (f"| Latent PI controllers (20) | {pi_success:.1f} | 87.2 | {pi_success - 87.2:+.1f} | "
            f"{pi_auc:.1f} | 65.2 | {pi_auc - 65.24:+.1f} |") in summary
    as_json = report.claims_to_json(claims)
    assert [c["number"] for c in as_json] == [1, 2, 3, 4, 5, 6]


def test_an_underpowered_summary_says_how_many_seeds_would_resolve_it():
    rng = np.random.default_rng(1)
    values = {table: {cell: v + 15.0 * rng.standard_normal(5) for cell, v in cells.items()}
              for table, cells in paper_like_values().items()}
    claims = verdicts.fetchpush_claims(values) + [verdicts.letter_claim(fake_fig2_results(-0.5))]
    summary = render(claims, values).split("## The claims")[0]
    parts = [c for claim in claims for c in claim.comparisons if c.verdict == "underpowered"]
    assert parts
    most = max(c.seeds_to_resolve for c in parts)
    assert f"Resolving them would take up to {most:,} seeds per arm" in summary
    assert f"In {len(parts)} comparisons the paper's own gaps" in summary


def test_write_report_passes_disturbance_records_to_claim_6(tmp_path, monkeypatch):
    monkeypatch.setenv("LATENTPI_FIGURES_DIR", str(tmp_path))
    values = paper_like_values()
    seen = {}

    def fake_judge_all(fetchpush_records, letter_records, settings, disturbance_records=()):
        seen["disturbance_records"] = list(disturbance_records)
        return (verdicts.fetchpush_claims(values) + [verdicts.letter_claim(fake_fig2_results(-0.5))]
                + [verdicts.disturbance_claim([*fetchpush_records, *disturbance_records])]), values

    monkeypatch.setattr(report, "judge_all", fake_judge_all)
    settings, letters = fs.sweep_settings("quick"), letters_settings.fig2_settings("quick")
    ctx = context.RunContext("quick", tmp_path, tmp_path / "results", command="test")
    written = report.write_report([], [], settings, letters, {}, ctx)
    assert [path.name for path in written] == ["report.md", "report_claims.json"]
    assert "Not evaluated: no Table III records" in written[0].read_text() and seen["disturbance_records"] == []
    written = report.write_report([], [], settings, letters, {}, ctx, disturbance_records=disturbance_records())
    assert "### Claim 6: reproduced" in written[0].read_text()
    assert [c["number"] for c in json.loads(written[1].read_text())] == [1, 2, 3, 4, 5, 6]
    provenance = json.loads((tmp_path / "report.md.provenance.json").read_text())
    assert provenance["power"] == verdicts.POWER and provenance["alpha"] == verdicts.ALPHA


def test_a_claim_unresolved_in_direction_but_excluding_the_papers_size_says_so():
    # PI and MDN tie (within 1 point) over 5 seeds, the paper says PI is 18.7 points higher.
    pi, mdn = [92.0, 93.0, 92.5, 93.5, 92.0], [92.5, 92.0, 93.0, 93.0, 92.5]
    tie = verdicts.Comparison("Table Ia, C = 100", "latent PI", "MDN", "greater", 0.0, pi, mdn,
                            paper_diff=18.67).judge()
    assert tie.interval_verdict == "inconclusive" and tie.contradicts_paper_size
    claim = verdicts.decide_claim(1, verdicts.CLAIM_TEXTS[0], [tie])
    assert claim.verdict == "not resolved" and claim.size_contradicted == [tie.statement]
    sentence = report._size_sentence([claim])
    assert sentence.startswith("- **Direction not resolved, but the paper's size excluded**: 1: ")
    assert "1 of 1 comparisons" in sentence and "1 after Holm's correction" in sentence
    within = verdicts.Comparison("Table Ia, C = 100", "latent PI", "MDN", "greater", 0.0, pi, mdn,
                               paper_diff=0.5).judge()
    assert not within.contradicts_paper_size
    assert report._size_sentence([verdicts.decide_claim(1, verdicts.CLAIM_TEXTS[0], [within])]) == ""
