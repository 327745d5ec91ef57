"""The paper's claims as comparisons between methods, each judged from per-seed results.

A claim is a list of *comparisons*: one method against another in one cell, e.g. "Table Ia,
C = 20: latent PI higher than latent P". A comparison (:class:`Comparison`) bootstraps the
difference of the two methods' means over seeds
(:func:`latentpi_lite.core.statistics.bootstrap_difference`: 95 % percentile interval, 10 000
resamples, seeds resampled independently per method, since different seeds train different
models) and reads a verdict off the interval (:func:`~latentpi_lite.core.statistics.claim_verdict`):

* ``reproduced``: the whole interval lies where the claim says;
* ``not reproduced``: the whole interval lies on the other side;
* ``inconclusive``: the interval straddles the boundary;
* ``underpowered`` (:func:`~latentpi_lite.core.statistics.powered_verdict`): the interval did not
  confirm the claim, and the gap the paper's own means show in that cell is smaller than the
  smallest difference our seeds can detect (two-sided two-sample t-test, 80 % power, alpha 0.05,
  from the pooled seed std); the comparison says how many seeds per arm would resolve it.

A claim is reproduced when all of its comparisons are; not reproduced when any one is; else
underpowered when any one is; else inconclusive. "On par" means a difference within
:data:`ON_PAR_MARGIN_POINTS` percentage points. Each comparison also carries the probability of
improvement (Mann-Whitney U / (n m), :func:`~latentpi_lite.core.statistics.probability_of_improvement`).

Claims 1-4 read the FetchPush tables, claim 5 Fig. 2's letters (in each model's latent space,
at every noise level above zero; the same comparisons in the shared 3-D position space ride along
as checks), claim 6 the disturbance evaluation of FetchPush records that carry
``"disturbance_success_percent"`` (our Table III; :func:`disturbance_claim`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from latentpi_lite.core import statistics
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.methods import LABELS as METHOD_LABELS  # "latent_pi" -> "latent PI", ...
from latentpi_lite.experiments.paper import claims as paper_claims

ON_PAR_MARGIN_POINTS = 2.0
"""Percentage points within which two methods count as on par (the paper's stds are 1-6 points)."""

POWER, ALPHA = 0.8, 0.05
"""The power and two-sided level at which a comparison's smallest detectable difference is computed."""

#: What a comparison, or a judged claim, can be.
VERDICTS = (*statistics.VERDICTS, statistics.UNDERPOWERED)
NOT_EVALUATED = "not evaluated"
"""A claim with no records to judge it from (claim 6 before any Table III job has run)."""

TABLE_LABELS = {"table_1a": "Table Ia", "table_1b": "Table Ib", "table_2a": "Table IIa", "table_2b": "Table IIb"}

DISTURBANCE_CLAIM_TEXT = ("Latent PI rejects slowly varying disturbances better than latent P "
                          "(the abstract; our Table III: actuation bias, actuation drift, sensor offset).")


class _ClaimTexts(Sequence):
    """The paper's five claims, in its order (package data, :mod:`latentpi_lite.experiments.paper`,
    read each time it is indexed, never at import), then the abstract's sixth."""

    def _texts(self) -> tuple[str, ...]:
        return (*paper_claims(), DISTURBANCE_CLAIM_TEXT)

    def __getitem__(self, index):
        return self._texts()[index]

    def __len__(self) -> int:
        return len(self._texts())

    def __iter__(self) -> Iterator[str]:
        return iter(self._texts())

    def __repr__(self) -> str:
        return repr(self._texts())


#: The six claims' texts: a sequence of str, the paper's five then the abstract's sixth.
CLAIM_TEXTS: Sequence[str] = _ClaimTexts()

DISTURBANCE_KINDS = ("actuation_bias", "actuation_drift", "sensor_offset")
DISTURBANCE_N_SKILLS, DISTURBANCE_DATA_FRACTION = 20, 1.0
"""Claim 6 compares latent PI and latent P at C = 20 on 100 % of the data."""


def _plain_statement(a: str, b: str, direction: str, margin: float) -> str:
    """``"latent PI on par with or below latent P (at most 2 points above)"``, etc."""
    def within(words: str) -> str:
        return f" ({words.format(margin=f'{margin:g}')})" if margin else ""

    by = f" by more than {margin:g} points" if margin else ""
    return {"greater": f"{a} higher than {b}{by}",
            "less": f"{a} lower than {b}{by}",
            "equal_or_greater": f"{a} on par with or higher than {b}" + within("at most {margin} points lower"),
            "equal_or_less": f"{a} on par with or lower than {b}" + within("at most {margin} points higher"),
            "equal": f"{a} on par with {b}" + within("within {margin} points"),
            }[direction]


@dataclass
class Comparison:
    """``a`` against ``b`` in one cell: what the claim says of ``mean(a) - mean(b)``, and the verdict.

    ``paper_diff``: the paper's mean(a) - mean(b) in that cell (None where it reports no number).
    :meth:`judge` fills the rest: the bootstrap interval, the probability of improvement, the
    pooled std and the smallest difference detectable with these seeds, ``claim_gap``
    (:func:`~latentpi_lite.core.statistics.claim_gap` of ``paper_diff``), the seeds per arm that
    would detect that gap, the interval's verdict and the final one.
    """

    source: str                        # e.g. "Table Ia, C = 20"
    a_label: str
    b_label: str
    direction: str                     # a statistics.claim_verdict direction
    margin: float
    a_values: list[float]              # per seed
    b_values: list[float]
    paper_diff: float | None = None
    mean_diff: float = float("nan")
    ci_low: float = float("nan")
    ci_high: float = float("nan")
    prob_improvement: float = float("nan")            # Mann-Whitney U / (n m)
    bootstrap_share_a_greater: float = float("nan")   # share of replicates with mean(a*) > mean(b*)
    pooled_std: float = float("nan")
    detectable_diff: float = float("nan")             # at POWER, ALPHA, with these seeds
    claim_gap: float | None = None
    seeds_to_resolve: int | None = None               # per arm, for claim_gap at POWER, ALPHA
    interval_verdict: str = "inconclusive"
    verdict: str = "inconclusive"

    def judge(self) -> "Comparison":
        if len(self.a_values) < 2 or len(self.b_values) < 2:
            self.interval_verdict = self.verdict = "inconclusive"   # a bootstrap over one seed says nothing
            return self
        diff = statistics.bootstrap_difference(self.a_values, self.b_values)
        self.mean_diff, self.ci_low, self.ci_high = diff["mean_diff"], diff["ci_low"], diff["ci_high"]
        self.bootstrap_share_a_greater = diff["bootstrap_share_a_greater"]
        self.prob_improvement = statistics.probability_of_improvement(self.a_values, self.b_values)
        self.pooled_std = statistics.pooled_std(self.a_values, self.b_values)
        self.detectable_diff = statistics.detectable_difference(len(self.a_values), len(self.b_values),
                                                                self.pooled_std, POWER, ALPHA)
        self.interval_verdict = statistics.claim_verdict(diff, direction=self.direction, margin=self.margin)
        if self.paper_diff is not None:
            self.claim_gap = statistics.claim_gap(self.paper_diff, self.direction, self.margin)
            if self.claim_gap > 0:
                self.seeds_to_resolve = statistics.seeds_to_detect(self.claim_gap, self.pooled_std, POWER, ALPHA)
        self.verdict = statistics.powered_verdict(self.interval_verdict, self.claim_gap, self.detectable_diff)
        return self

    @property
    def statement(self) -> str:
        """In plain words, e.g.
        ``"Table Ia, C = 5: latent PI on par with or lower than latent P (at most 2 points higher)"``."""
        return f"{self.source}: {_plain_statement(self.a_label, self.b_label, self.direction, self.margin)}"


@dataclass
class ClaimResult:
    number: int
    text: str
    verdict: str                       # one of VERDICTS, or NOT_EVALUATED
    comparisons: list[Comparison]
    checks: list[Comparison] = field(default_factory=list)     # reported, not part of the verdict
    note: str = ""
    checks_title: str = ""             # what the checks are, e.g. "Check in position space"

    def counts(self) -> dict[str, int]:
        return {verdict: sum(c.verdict == verdict for c in self.comparisons) for verdict in VERDICTS}

    def seeds_to_resolve(self) -> tuple[int | None, bool]:
        """``(most seeds per arm any underpowered comparison needs, whether one needs more than can be counted)``."""
        needed = [c.seeds_to_resolve for c in self.comparisons if c.verdict == statistics.UNDERPOWERED]
        known = [n for n in needed if n is not None]
        return (max(known) if known else None), any(n is None for n in needed)


def combine_verdicts(verdicts: Iterable[str]) -> str:
    """All reproduced -> reproduced; any not reproduced -> not reproduced; else any underpowered
    -> underpowered; else inconclusive."""
    verdicts = list(verdicts)
    unknown = [v for v in verdicts if v not in VERDICTS]
    if unknown or not verdicts:
        raise ValueError(f"verdicts must be a non-empty list of {VERDICTS}, got {verdicts!r}")
    if all(v == "reproduced" for v in verdicts):
        return "reproduced"
    for verdict in ("not reproduced", statistics.UNDERPOWERED):
        if verdict in verdicts:
            return verdict
    return "inconclusive"


# ------------------------------------------------------------------------------ FetchPush claims

TableValues = dict[str, dict[tuple[str, float], np.ndarray]]
"""table -> (method, column) -> per-seed values (column: C, or the data fraction)."""


def fetchpush_table_values(records: Sequence[dict], settings) -> TableValues:
    """Per-seed values of every cell of the four tables from the FetchPush sweep's records
    (``settings``: the :class:`~latentpi_lite.experiments.fetchpush.settings.FetchPushSettings` behind them)."""
    values: TableValues = {}
    for table in layout.TABLES:
        data = ef.build_table(table, records, settings)
        methods = {cell.row: cell.method for cell in ef.table_cells(table)}
        values[table] = {(methods[row], column): np.array([per_seed[s] for s in sorted(per_seed)])
                         for (row, column), per_seed in data.values.items()}
    return values


def paper_mean(table: str, method: str, column: float) -> float:
    """The paper's mean (%) of ``method`` in ``table`` at ``column``."""
    row = next(cell.row for cell in ef.table_cells(table) if cell.method == method)
    return ef.PAPER_VALUES[table][(row, method)][column][0]


def _compare(values: TableValues, table: str, column: float, a: str, b: str, direction: str,
             margin: float = 0.0) -> Comparison:
    label = ef.column_label(table, column) + ("" if layout.TABLE_SPECS[table]["axis"] == "n_skills" else " data")
    paper_diff = paper_mean(table, a, column) - paper_mean(table, b, column)
    return Comparison(f"{TABLE_LABELS[table]}, {label}", METHOD_LABELS[a], METHOD_LABELS[b], direction,
                      margin, values[table][(a, column)].tolist(), values[table][(b, column)].tolist(),
                      paper_diff=paper_diff).judge()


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

    ``results`` is a :class:`latentpi_lite.experiments.letters.stats.Fig2Results`; values are each model
    seed's Fréchet distance averaged over the letter's steps. The paper gives no numbers (a figure only).
    """
    from latentpi_lite.experiments.letters import stats as letters_stats
    from latentpi_lite.experiments.letters import settings as letters_settings

    comparisons = []
    for letter in results.letters:
        for kind in letters_settings.NOISE_KINDS:
            p_values = letters_stats.mean_over_time(results, space, letter, kind, "latent_p")     # (S, L)
            pi_values = letters_stats.mean_over_time(results, space, letter, kind, "latent_pi")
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
                            "check uses the shared 3-D pen positions. The paper gives no numbers here.",
                       checks_title="Check in position space")


# ------------------------------------------------------------------------------ the disturbance claim

def _disturbance_entry(record: dict) -> dict[str, list[float]]:
    """The record's ``{kind: [success % per level]}``, checked (ValueError names the record)."""
    result, key = record["result"], record.get("key", "?")
    entry = result["disturbance_success_percent"]
    if not isinstance(entry, dict):
        raise ValueError(f"record {key}: disturbance_success_percent must be a dict {{kind: [%]}}, got {entry!r}")
    levels = result.get("disturbance_levels", {})
    checked = {}
    for kind, rates in entry.items():
        array = statistics.as_finite_array(rates, f"record {key}: disturbance_success_percent[{kind!r}]", ndim=1)
        if np.any((array < 0) | (array > 100)):
            raise ValueError(f"record {key}: disturbance_success_percent[{kind!r}] = {rates!r} is not in [0, 100] %")
        if kind in levels and len(levels[kind]) != array.shape[0]:
            raise ValueError(f"record {key}: {array.shape[0]} success rates for {len(levels[kind])} "
                             f"disturbance_levels[{kind!r}]")
        checked[kind] = array.tolist()
    return checked


def disturbance_values(records: Iterable[dict]) -> dict[str, dict[int, dict[str, list[float]]]]:
    """method -> seed -> {kind: [success % per level]} of the latent P / PI records with a disturbance evaluation.

    Only records at C = 20 and 100 % data whose ``"disturbance_success_percent"`` is a non-empty
    dict count (a job without a disturbance grid records ``{}``); a record listed twice (same key)
    counts once. Two different records for one method and seed, or
    records with different kinds or numbers of levels, raise ``ValueError``.
    """
    by_key = {}
    for record in records:
        job, result = record["job"], record["result"]
        if (result.get("disturbance_success_percent") and job["method"] in ("latent_pi", "latent_p")
                and job.get("n_skills") == DISTURBANCE_N_SKILLS
                and float(job.get("data_fraction", 0.0)) == DISTURBANCE_DATA_FRACTION):
            by_key.setdefault(record.get("key", id(record)), record)
    values: dict[str, dict[int, dict[str, list[float]]]] = {}
    keys: dict[tuple[str, int], str] = {}
    shape = None
    for key, record in by_key.items():
        method, seed = record["job"]["method"], int(record["job"]["seed"])
        if (method, seed) in keys:
            raise ValueError(f"two disturbance records for {method} seed {seed}: {keys[(method, seed)]} and {key}")
        keys[(method, seed)] = key
        entry = _disturbance_entry(record)
        record_shape = {kind: len(rates) for kind, rates in entry.items()}
        if shape is not None and record_shape != shape:
            raise ValueError(f"record {key}: disturbance kinds and levels {record_shape} differ from {shape}")
        shape = record_shape
        values.setdefault(method, {})[seed] = entry
    return values


def disturbance_claim(records: Iterable[dict]) -> ClaimResult:
    """Claim 6: per seed, the mean over every kind and level of the disturbance success rate, PI vs P.

    Records without a disturbance evaluation are ignored; with none for either method
    the claim is :data:`NOT_EVALUATED`. Each kind's own comparison (mean over its levels) rides
    along as a check. The paper gives no numbers for it, so no comparison is "underpowered".
    """
    values = disturbance_values(records)
    if not all(values.get(method) for method in ("latent_pi", "latent_p")):
        return ClaimResult(6, CLAIM_TEXTS[5], NOT_EVALUATED, [],
                           note="no Table III records (FetchPush jobs with a disturbance evaluation).")

    def per_seed(method: str, kinds: Sequence[str]) -> list[float]:
        return [float(np.mean([rate for kind in kinds for rate in values[method][seed][kind]]))
                for seed in sorted(values[method])]

    kinds = list(next(iter(values["latent_pi"].values())))
    where = f"Table III, C = {DISTURBANCE_N_SKILLS}, {100 * DISTURBANCE_DATA_FRACTION:.0f} % data"
    main = Comparison(f"{where}, mean success over every disturbance kind and level", "latent PI", "latent P",
                      "greater", 0.0, per_seed("latent_pi", kinds), per_seed("latent_p", kinds)).judge()
    checks = [Comparison(f"{where}, {kind.replace('_', ' ')} (mean over levels)", "latent PI", "latent P",
                         "greater", 0.0, per_seed("latent_pi", [kind]), per_seed("latent_p", [kind])).judge()
              for kind in kinds]
    return ClaimResult(6, CLAIM_TEXTS[5], combine_verdicts([main.verdict]), [main], checks=checks,
                       note="Success rate (%) under each disturbance, averaged over every kind and level "
                            f"({', '.join(kinds)}); one value per model seed.",
                       checks_title="Per disturbance kind")


def judge_all(fetchpush_records: Sequence[dict], letter_records: Sequence[dict], fetchpush_settings,
              disturbance_records: Sequence[dict] = ()) -> tuple[list[ClaimResult], TableValues]:
    """The six claims judged from the sweeps' records (nothing is run), and the table values.

    Claim 6 reads the disturbance evaluation from ``fetchpush_records`` and ``disturbance_records`` together.
    """
    from latentpi_lite.experiments.letters import stats as letters_stats

    values = fetchpush_table_values(fetchpush_records, fetchpush_settings)
    letter_results = letters_stats.collect_fig2(list(letter_records))
    return (fetchpush_claims(values) + [letter_claim(letter_results)]
            + [disturbance_claim([*fetchpush_records, *disturbance_records])]), values
