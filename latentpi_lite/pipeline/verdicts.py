"""The paper's claims as comparisons between methods, each judged from per-seed results.

A claim is a list of *comparisons*: one method against another in one cell, e.g. "Table Ia,
C = 20: latent PI higher than latent P". A comparison (:class:`Comparison`) takes the interval
of the difference of the two methods' means over seeds that
:func:`latentpi_lite.core.intervals.welch_difference` gives (:data:`INTERVAL_CONFIDENCE`
two-sided; unequal variances, Hsu's min(n) - 1 degrees of freedom, each arm's variance floored
at its episodes' binomial variance for success rates; its coverage is measured, docs/decisions.md
issue 24) and reads a verdict off it (:func:`~latentpi_lite.experiments.claim_rule.claim_verdict`):

* ``reproduced``: the whole interval lies where the claim says;
* ``not reproduced``: the whole interval lies on the other side;
* ``inconclusive``: the interval straddles the boundary;
* ``underpowered`` (:func:`~latentpi_lite.experiments.claim_rule.powered_verdict`): the interval did not
  confirm the claim, and the gap the paper's own means show in that cell is smaller than the
  smallest difference our seeds can detect (two-sided t-test with the interval's degrees of freedom,
  80 % power, alpha 0.05, from the pooled seed std); the comparison says how many seeds per arm
  would resolve it.

Each comparison also says whether its interval excludes the paper's own difference
(``contradicts_paper_size``). A claim is decided by :mod:`latentpi_lite.experiments.claim_rule`:
**reproduced** when every comparison holds (intersection-union), **not reproduced** when Holm's
procedure finds one contradicted, else **not resolved** (reason "underpowered" where a comparison
is). The rule's error rates, simulated with our seed spreads, ride along
(:func:`claim_operating_characteristics`). "On par" means a difference within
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
from latentpi_lite.core import intervals
from latentpi_lite.experiments import claim_rule
from latentpi_lite.experiments.claim_rule import (  # the verdict vocabulary, beside the verdicts
    CLAIM_DIRECTIONS, CLAIM_VERDICTS, NOT_RESOLVED, UNDERPOWERED, claim_gap, claim_verdict, powered_verdict)
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.methods import LABELS as METHOD_LABELS  # "latent_pi" -> "latent PI", ...
from latentpi_lite.experiments.paper import claims as paper_claims
from latentpi_lite.pipeline.table_values import (METRIC_LABELS, TABLE_LABELS, TableValues, cell_models,
                                                 fetchpush_table_values, paper_mean)

ON_PAR_MARGIN_POINTS = 2.0
"""Percentage points within which two methods count as on par (the paper's stds are 1-6 points)."""

POWER, ALPHA = 0.8, 0.05
"""The power and two-sided level at which a comparison's smallest detectable difference is computed."""

POWER_DF_RULE = "hsu"
"""The power is that of the test the verdicts' interval makes: Hsu's ``min(n_a, n_b) - 1`` degrees of freedom."""

INTERVAL_CONFIDENCE = 0.95
"""Two-sided confidence of every comparison's interval (the claim rule's one-sided level is half of 1 - it)."""

OC_REPEATS = 4000
"""Simulated experiments behind each claim's error rates (:func:`claim_operating_characteristics`)."""

#: What a comparison can be.
VERDICTS = (*claim_rule.VERDICTS, UNDERPOWERED)
NOT_EVALUATED = "not evaluated"
"""A claim with no records to judge it from (claim 6 before any Table III job has run)."""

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
    ``n_episodes``: episodes behind each per-seed value where they are success rates (floors the
    interval's variance at the binomial one; None: no floor). ``metric``, ``a_cell``, ``b_cell``:
    what is measured and which trained models each side is (a comparison read by two claims is
    one comparison: :func:`distinct_comparisons`). :meth:`judge` fills the rest: the interval
    (``se``, ``df``), the one-sided p-values of the claim rule, the probability of improvement,
    the pooled std and the smallest difference detectable with these seeds, ``claim_gap``
    (:func:`~latentpi_lite.experiments.claim_rule.claim_gap` of ``paper_diff``), the seeds per arm that
    would detect that gap, whether the interval excludes the paper's own difference, the interval's
    verdict and the final one. ``holm_contradicts`` is set by the claim (:func:`decide_claim`).
    """

    source: str                        # e.g. "Table Ia, C = 20"
    a_label: str
    b_label: str
    direction: str                     # a claim_rule.claim_verdict direction
    margin: float
    a_values: list[float]              # per seed
    b_values: list[float]
    paper_diff: float | None = None
    paper_a: float | None = None       # the paper's mean of a (and b) in that cell, where it gives one
    paper_b: float | None = None
    n_episodes: int | None = None
    metric: str = ""                   # e.g. "success", "robustness AUC"
    a_cell: tuple | None = None        # (metric, method, n_skills, data_fraction) of a's models
    b_cell: tuple | None = None
    mean_diff: float = float("nan")
    ci_low: float = float("nan")
    ci_high: float = float("nan")
    se: float = float("nan")
    df: float = float("nan")
    interval_method: str = ""
    p_holds: float = 1.0               # one-sided: small when the claim holds
    p_contradicts: float = 1.0         # one-sided: small when the claim is contradicted
    p_paper_size: float = 1.0          # two-sided: small when our interval excludes paper_diff
    contradicts_paper_size: bool | None = None     # the 95 % interval excludes paper_diff
    holm_contradicts: bool = False     # contradicted after Holm over its claim's comparisons
    prob_improvement: float = float("nan")            # Mann-Whitney U / (n m)
    pooled_std: float = float("nan")
    detectable_diff: float = float("nan")             # at POWER, ALPHA, with these seeds
    claim_gap: float | None = None
    seeds_to_resolve: int | None = None               # per arm, for claim_gap at POWER, ALPHA
    interval_verdict: str = "inconclusive"
    verdict: str = "inconclusive"

    def judge(self) -> "Comparison":
        if len(self.a_values) < 2 or len(self.b_values) < 2:
            self.interval_verdict = self.verdict = "inconclusive"   # an interval over one seed says nothing
            return self
        diff = intervals.welch_difference(self.a_values, self.b_values, INTERVAL_CONFIDENCE, self.n_episodes)
        self.mean_diff, self.ci_low, self.ci_high = diff["mean_diff"], diff["ci_low"], diff["ci_high"]
        self.se, self.df, self.interval_method = diff["se"], diff["df"], diff["method"]
        holds, contradicts = claim_rule.one_sided_p_values(self.mean_diff, self.se, self.df, self.direction,
                                                           self.margin)
        self.p_holds, self.p_contradicts = float(holds), float(contradicts)
        self.prob_improvement = statistics.probability_of_improvement(self.a_values, self.b_values)
        self.pooled_std = statistics.pooled_std(self.a_values, self.b_values)
        self.detectable_diff = statistics.detectable_difference(len(self.a_values), len(self.b_values),
                                                                self.pooled_std, POWER, ALPHA, POWER_DF_RULE)
        self.interval_verdict = claim_verdict(diff, direction=self.direction, margin=self.margin)
        if self.paper_diff is not None:
            self.claim_gap = claim_gap(self.paper_diff, self.direction, self.margin)
            if self.claim_gap > 0:
                self.seeds_to_resolve = statistics.seeds_to_detect(self.claim_gap, self.pooled_std, POWER, ALPHA,
                                                                   df_rule=POWER_DF_RULE)
            self.contradicts_paper_size = not (self.ci_low <= self.paper_diff <= self.ci_high)
            self.p_paper_size = float(claim_rule.size_p_values(self.mean_diff, self.se, self.df, self.paper_diff))
        self.verdict = powered_verdict(self.interval_verdict, self.claim_gap, self.detectable_diff)
        return self

    @property
    def statement(self) -> str:
        """In plain words, e.g.
        ``"Table Ia, C = 5: latent PI on par with or lower than latent P (at most 2 points higher)"``."""
        return f"{self.source}: {_plain_statement(self.a_label, self.b_label, self.direction, self.margin)}"

    @property
    def identity(self) -> tuple:
        """What makes two comparisons the same one: both sides' models, the metric and the claim
        (the statement where the cells are unknown)."""
        if self.a_cell is None or self.b_cell is None:
            return (self.statement,)
        return (self.a_cell, self.b_cell, self.direction, self.margin)


@dataclass
class ClaimResult:
    number: int
    text: str
    verdict: str                       # one of CLAIM_VERDICTS, or NOT_EVALUATED
    comparisons: list[Comparison]
    checks: list[Comparison] = field(default_factory=list)     # reported, not part of the verdict
    note: str = ""
    checks_title: str = ""             # what the checks are, e.g. "Check in position space"
    reason: str = ""                   # why not resolved: "underpowered" or "inconclusive"
    size_contradicted: list[str] = field(default_factory=list)  # statements whose paper size Holm excludes
    false_reproduced_rate_if_equal: float | None = None
    false_not_reproduced_rate_if_paper_true: float | None = None
    power_if_paper_true: float | None = None

    def counts(self) -> dict[str, int]:
        return {verdict: sum(c.verdict == verdict for c in self.comparisons) for verdict in VERDICTS}

    def seeds_to_resolve(self) -> tuple[int | None, bool]:
        """``(most seeds per arm any comparison the claim still needs would take, whether one needs
        more than can be counted)``: over the comparisons not reproduced whose paper gap lies inside the claim."""
        needed = [c.seeds_to_resolve for c in self.comparisons
                  if c.verdict != "reproduced" and c.claim_gap is not None and c.claim_gap > 0]
        known = [n for n in needed if n is not None]
        return (max(known) if known else None), any(n is None for n in needed)


def _p_values(comparisons) -> tuple[np.ndarray, np.ndarray]:
    holds, contradicts = [], []
    for c in comparisons:
        get = c.get if isinstance(c, dict) else (lambda name, c=c: getattr(c, name, None))
        if get("p_holds") is None or get("p_contradicts") is None:
            raise ValueError(f"combine_verdicts needs comparisons with p_holds and p_contradicts "
                             f"(judged by this version), got {c!r}")
        holds.append(float(get("p_holds")))
        contradicts.append(float(get("p_contradicts")))
    return np.array(holds), np.array(contradicts)


def combine_verdicts(comparisons: Iterable) -> str:
    """The claim rule (:func:`~latentpi_lite.experiments.claim_rule.decide_claims`) on judged comparisons
    (:class:`Comparison` or their JSON dicts): one of :data:`CLAIM_VERDICTS`."""
    comparisons = list(comparisons)
    if not comparisons:
        raise ValueError("combine_verdicts needs at least one comparison, got none")
    holds, contradicts = _p_values(comparisons)
    return CLAIM_VERDICTS[int(claim_rule.decide_claims(holds, contradicts))]


def decide_claim(number: int, text: str, comparisons: list[Comparison], **fields) -> ClaimResult:
    """A :class:`ClaimResult` with the claim rule's verdict, the reason a claim is not resolved
    (``"underpowered"`` where one of its comparisons is, else ``"inconclusive"``), each
    comparison's Holm flag, and the comparisons whose paper size Holm's procedure (two-sided,
    family-wise 2 x :data:`~latentpi_lite.experiments.claim_rule.LEVEL`) excludes."""
    verdict = combine_verdicts(comparisons)
    _, contradicts = _p_values(comparisons)
    for c, flag in zip(comparisons, claim_rule.holm_reject(contradicts)):
        c.holm_contradicts = bool(flag)
    reason = ""
    if verdict == NOT_RESOLVED:
        reason = UNDERPOWERED if any(c.verdict == UNDERPOWERED for c in comparisons) else "inconclusive"
    sized = [c for c in comparisons if c.paper_diff is not None]
    excluded = []
    if sized:
        flags = claim_rule.holm_reject([c.p_paper_size for c in sized], 2 * claim_rule.LEVEL)
        excluded = [c.statement for c, flag in zip(sized, flags) if flag]
    return ClaimResult(number, text, verdict, comparisons, reason=reason, size_contradicted=excluded, **fields)


def distinct_comparisons(claims: Iterable[ClaimResult]) -> list[Comparison]:
    """Every claim's comparisons, each counted once (:attr:`Comparison.identity`), in first-seen order."""
    seen: dict[tuple, Comparison] = {}
    for claim in claims:
        for c in claim.comparisons:
            seen.setdefault(c.identity, c)
    return list(seen.values())


def counts_by_opponent(claims: Iterable[ClaimResult]) -> list[dict]:
    """Distinct comparisons (:func:`distinct_comparisons`) counted per ``(a, b, metric)``:
    rows ``{"a", "b", "metric", "n", "contradicts_paper_size", verdict: count for each of VERDICTS}``."""
    rows: dict[tuple, dict] = {}
    for c in distinct_comparisons(claims):
        row = rows.setdefault((c.a_label, c.b_label, c.metric), {
            "a": c.a_label, "b": c.b_label, "metric": c.metric, "n": 0, "contradicts_paper_size": 0,
            **{verdict: 0 for verdict in VERDICTS}})
        row["n"] += 1
        row[c.verdict] += 1
        row["contradicts_paper_size"] += bool(c.contradicts_paper_size)
    return list(rows.values())


def claim_operating_characteristics(comparisons: Sequence[Comparison], n_repeats: int = OC_REPEATS,
                                    seed: int = 0, holm: bool = True) -> dict[str, float | None]:
    """The claim rule's simulated error rates for these comparisons
    (:func:`~latentpi_lite.experiments.claim_rule.operating_characteristics`): each distinct cell
    (``a_cell``/``b_cell``) simulated with our seeds' std and count, and, for "paper true", the
    paper's mean of that cell. None for each rate where a comparison lacks cells, seeds or a paper number."""
    cells: dict[tuple, int] = {}
    stds, seeds, episodes, means = [], [], [], []
    simulated = []
    for c in comparisons:
        if c.a_cell is None or c.b_cell is None or c.paper_diff is None or min(len(c.a_values), len(c.b_values)) < 2:
            return dict.fromkeys(("false_reproduced_rate_if_equal", "false_not_reproduced_rate_if_paper_true",
                                  "power_if_paper_true"))
        index = []
        for cell, values, paper in ((c.a_cell, c.a_values, c.paper_a), (c.b_cell, c.b_values, c.paper_b)):
            if cell not in cells:
                cells[cell] = len(stds)
                stds.append(float(np.std(values, ddof=1)))
                seeds.append(len(values))
                episodes.append(c.n_episodes)
                means.append(paper)
            index.append(cells[cell])
        simulated.append(claim_rule.SimulatedComparison(index[0], index[1], c.direction, c.margin))
    return claim_rule.operating_characteristics(np.array(means), np.array(stds), seeds, simulated, episodes,
                                                n_repeats, seed, holm=holm)


# ------------------------------------------------------------------------------ FetchPush claims

def _compare(values: TableValues, table: str, column: float, a: str, b: str, direction: str,
             margin: float = 0.0, n_episodes: int | None = None) -> Comparison:
    label = ef.column_label(table, column) + ("" if layout.TABLE_SPECS[table]["axis"] == "n_skills" else " data")
    paper_a, paper_b = paper_mean(table, a, column), paper_mean(table, b, column)
    metric = layout.TABLE_SPECS[table]["metric"]
    return Comparison(f"{TABLE_LABELS[table]}, {label}", METHOD_LABELS[a], METHOD_LABELS[b], direction,
                      margin, values[table][(a, column)].tolist(), values[table][(b, column)].tolist(),
                      paper_diff=paper_a - paper_b, paper_a=paper_a, paper_b=paper_b,
                      n_episodes=n_episodes if metric == "success_percent" else None,
                      metric=METRIC_LABELS[metric], a_cell=cell_models(table, a, column),
                      b_cell=cell_models(table, b, column)).judge()


def fetchpush_claims(values: TableValues, n_episodes: int | None = None, n_repeats: int = OC_REPEATS
                     ) -> list[ClaimResult]:
    """Claims 1-4 (Tables Ia, Ib, IIa, IIb), each as its comparisons, judged by the claim rule, with
    its simulated error rates (:func:`claim_operating_characteristics`, ``n_repeats`` experiments).

    ``n_episodes``: test episodes per model (the settings' ``evaluation.n_test_episodes``); the
    success tables' intervals floor each arm's variance at their binomial variance (None: no floor).
    """
    margin = ON_PAR_MARGIN_POINTS
    n = n_episodes
    claim1 = [_compare(values, "table_1a", c, "latent_pi", other, "greater", n_episodes=n)
              for c in (20, 100) for other in ("latent_p", "mdn")]
    claim2 = [_compare(values, "table_1a", c, "latent_pi", other, "equal_or_less", margin, n)
              for c in (5, 10) for other in ("latent_p", "mdn")]
    claim3 = []
    for table in ("table_1b", "table_2b"):
        claim3 += [_compare(values, table, fraction, "latent_pi", other, "greater", n_episodes=n)
                   for fraction in (0.5, 0.75, 1.0) for other in ("latent_p", "mdn", "bc")]
        claim3.append(_compare(values, table, 0.25, "latent_p", "latent_pi", "greater", n_episodes=n))
    claim4 = [_compare(values, "table_2a", c, "latent_pi", other, "greater", n_episodes=n)
              for c in (20, 100) for other in ("latent_p", "mdn", "bc")]
    claim4 += [_compare(values, "table_2a", c, "latent_p", "latent_pi", "equal_or_greater", margin, n)
               for c in (5, 10)]
    notes = {
        3: "Each method at the C the paper reports (MDN 10, latent P and PI 20), on success (Ib) and AUC (IIb).",
        4: "BC (no skills) is IIa's constant row and is compared at every C.",
    }
    return [decide_claim(number, CLAIM_TEXTS[number - 1], parts, note=notes.get(number, ""),
                         **claim_operating_characteristics(parts, n_repeats, seed=number))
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
                    p_values[:, index].tolist(), pi_values[:, index].tolist(),
                    metric=f"Fréchet distance ({space})").judge())
    return comparisons


def letter_claim(results) -> ClaimResult:
    """Claim 5, judged in latent space; the position-space comparisons ride along as checks."""
    parts = letter_comparisons(results, "latent")
    return decide_claim(5, CLAIM_TEXTS[4], parts, checks=letter_comparisons(results, "position"),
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
                      "greater", 0.0, per_seed("latent_pi", kinds), per_seed("latent_p", kinds),
                      metric="disturbance success").judge()
    checks = [Comparison(f"{where}, {kind.replace('_', ' ')} (mean over levels)", "latent PI", "latent P",
                         "greater", 0.0, per_seed("latent_pi", [kind]), per_seed("latent_p", [kind]),
                         metric="disturbance success").judge()
              for kind in kinds]
    return decide_claim(6, CLAIM_TEXTS[5], [main], checks=checks,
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
    n_episodes = fetchpush_settings.evaluation.n_test_episodes
    return (fetchpush_claims(values, n_episodes) + [letter_claim(letter_results)]
            + [disturbance_claim([*fetchpush_records, *disturbance_records])]), values
