"""Fig. 2's aggregation and statistics: the cached job records stacked over seeds, and the numbers
the CSVs, the report and notebook 05 read (PI against P, growth with noise, writing extent).

:func:`collect_fig2` stacks the records of :func:`latentpi_lite.experiments.letters.figures.run_fig2_jobs`
into :class:`Fig2Results` (arrays ``(n_seeds, n_levels, T)``); every other function reads one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from latentpi_lite.core import intervals
from latentpi_lite.experiments import claim_rule
from latentpi_lite.experiments.letters.job import COMPARED_METHODS, EXPERIMENT, SPACES
from latentpi_lite.experiments.letters.settings import NOISE_KINDS
from latentpi_lite.tasks.letters import preprocessing as letters_prep


@dataclass
class Fig2Results:
    """The sweep's curves stacked over seeds.

    ================= ============================================= ==================================
    field             shape                                         meaning
    ================= ============================================= ==================================
    curves            ``{(space, letter, kind, method):``           Frechet distance per model seed,
                      ``(n_seeds, n_levels, T_letter)}``            noise level (zero first) and step
                                                                    (latent space: whitened per model)
    bias              the same keys and shapes                      its squared mean term alone
    levels            ``{kind: (n_levels,)}``                       noise stds, normalised units
    examples          ``{(letter, kind, method):``                  rollout positions of the first
                      ``(n_levels, N_EXAMPLE_ROLLOUTS, T, 3)}``     seed, data units
    noise_free_paths  ``{(letter, method): (n_seeds, T, 3)}``       each seed's noise-free rollout
    ablation_paths    ``{(letter, method): (n_seeds, T, 3)}``       the same, other window convention
                                                                    (PI only: the labelled ablation)
    ablation_reset    ``bool | None``                               that convention's reset setting
    spreads           ``{(letter, kind, method):``                  :func:`positional_spread` of
                      ``(n_seeds, n_levels)}``                      each level's rollouts
    stress            ``{(space, letter, kind, method):``           mean-over-time distance at the
                      ``(n_seeds,)}``                               kind's stress level
    stress_levels     ``{kind: float}``                             the stress levels
    data_spreads      ``{letter: float}``                           the same for the data
    seeds             ``{method: tuple}``                           the seeds stacked, in order
    ================= ============================================= ==================================
    """

    letters: tuple[str, ...]
    methods: tuple[str, ...]
    levels: dict[str, np.ndarray]
    seeds: dict[str, tuple[int, ...]]
    curves: dict[tuple[str, str, str, str], np.ndarray]
    examples: dict[tuple[str, str, str], np.ndarray]
    noise_free_paths: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    bias: dict[tuple[str, str, str, str], np.ndarray] = field(default_factory=dict)
    ablation_paths: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    ablation_reset: bool | None = None
    spreads: dict[tuple[str, str, str], np.ndarray] = field(default_factory=dict)
    data_spreads: dict[str, float] = field(default_factory=dict)
    stress: dict[tuple[str, str, str, str], np.ndarray] = field(default_factory=dict)
    stress_levels: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0                                  # summed job times
    records: list[dict] = field(default_factory=list, repr=False)


def _as_array(values: Any) -> np.ndarray:
    return np.array(values, dtype=np.float64)                # None (NaN in the job) -> nan


def collect_fig2(records: list[dict]) -> Fig2Results:
    """Stack the records of :func:`run_fig2_jobs` (any order) into :class:`Fig2Results`."""
    if not records:
        raise ValueError("no records to collect")
    first = records[0]["job"]
    params = dict((name, value) for name, value in first["params"])
    letter_names = tuple(params["letters"])
    by_method: dict[str, list[dict]] = {}
    for record in records:
        job = record["job"]
        if job["experiment"] != EXPERIMENT or job["method"] not in COMPARED_METHODS:
            raise ValueError(f"record {record.get('key')} is not a {EXPERIMENT} job: {job}")
        if job["params"] != first["params"] or job["n_skills"] != first["n_skills"]:
            raise ValueError(f"records mix settings: {job['params']} vs {first['params']}")
        by_method.setdefault(job["method"], []).append(record)
    methods = tuple(method for method in COMPARED_METHODS if method in by_method)
    levels = {kind: _as_array(records[0]["result"]["letters"][letter_names[0]]["levels"][kind])
              for kind in NOISE_KINDS}
    curves, examples, seeds, noise_free_paths, spreads, stress = {}, {}, {}, {}, {}, {}
    bias, ablation_paths, ablation_reset = {}, {}, None
    for method in methods:
        method_records = sorted(by_method[method], key=lambda record: record["job"]["seed"])
        seeds[method] = tuple(record["job"]["seed"] for record in method_records)
        if len(set(seeds[method])) != len(seeds[method]):
            raise ValueError(f"{method}: seeds repeated in the records: {seeds[method]}")
        for letter in letter_names:
            for kind in NOISE_KINDS:
                for space in SPACES:
                    curves[(space, letter, kind, method)] = np.stack(
                        [_as_array(record["result"]["letters"][letter]["curves"][space][kind])
                         for record in method_records])
                    bias[(space, letter, kind, method)] = np.stack(
                        [_as_array(record["result"]["letters"][letter]["bias"][space][kind])
                         for record in method_records])
                examples[(letter, kind, method)] = _as_array(
                    method_records[0]["result"]["letters"][letter]["examples"][kind])
                spreads[(letter, kind, method)] = np.stack(
                    [_as_array(record["result"]["letters"][letter]["spread"][kind])
                     for record in method_records])
                for space in SPACES:
                    stress[(space, letter, kind, method)] = _as_array(
                        [record["result"]["letters"][letter]["stress"][space][kind] for record in method_records])
            noise_free_paths[(letter, method)] = np.stack([      # level 0, first kept rollout
                _as_array(record["result"]["letters"][letter]["examples"][NOISE_KINDS[0]])[0, 0]
                for record in method_records])
            ablations = [record["result"]["window_ablation"] for record in method_records]
            if all(ablations):
                ablation_reset = bool(ablations[0]["reset_window_on_switch"])
                ablation_paths[(letter, method)] = np.stack(
                    [_as_array(ablation["noise_free"][letter]) for ablation in ablations])
    return Fig2Results(letters=letter_names, methods=methods, levels=levels, seeds=seeds,
                       curves=curves, examples=examples, noise_free_paths=noise_free_paths,
                       bias=bias, ablation_paths=ablation_paths, ablation_reset=ablation_reset,
                       spreads=spreads, stress=stress,
                       stress_levels={kind: float(level) for kind, level in records[0]["result"]["letters"][
                           letter_names[0]]["stress_levels"].items()},
                       data_spreads={letter: float(records[0]["result"]["letters"][letter]["data_spread"])
                                     for letter in letter_names},
                       wall_time_s=float(sum(record.get("wall_time_s", 0.0) for record in records)),
                       records=list(records))


def path_length(positions: np.ndarray) -> np.ndarray:
    """Length of 3-D paths ``positions (..., T, 3)`` -> ``(...)``: the sum of step lengths."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim < 2 or positions.shape[-1] != 3:
        raise ValueError(f"positions must have shape (..., T, 3), got {positions.shape}")
    return np.linalg.norm(np.diff(positions, axis=-2), axis=-1).sum(axis=-1)


def writing_extent(results: Fig2Results, sequences: letters_prep.LetterSequences) -> list[dict[str, Any]]:
    """How well the noise-free rollouts write each letter, against the data (data units, 3-D).

    Per letter and head, over the model seeds' noise-free rollouts ``paths (S, T, 3)``:

    ====================== ==========================================================================
    column                 meaning
    ====================== ==========================================================================
    rollout_path_length    path length (sum of step lengths), mean over seeds; ``_min``/``_max``
    data_path_length       the data's mean path length
    path_length_ratio      ``rollout_path_length / data_path_length`` (mean over seeds of each ratio)
    position_error         mean over steps of ``|path_t - mean_data_t|``, mean over seeds (``_max``:
                           the worst seed), where ``mean_data_t`` is the data's per-step mean path
    data_spread            the same for the data's own samples: mean over samples and steps of
                           ``|x_t - mean_data_t|``; a rollout with ``position_error`` near it is
                           as close to the mean letter as a typical demonstration
    end_point_error        distance of the last state from the data's mean end point, mean over seeds
    ====================== ==========================================================================
    """
    rows = []
    for letter in results.letters:
        members = np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))
        length = int(sequences.lengths[members].max())
        data_paths = sequences.positions[members, :length]
        data_length = float(path_length(data_paths).mean())
        mean_path = data_paths.mean(axis=0)                                  # (T, 3)
        data_spread = float(np.linalg.norm(data_paths - mean_path, axis=-1).mean())
        for method in results.methods:
            paths = results.noise_free_paths[(letter, method)]               # (S, T, 3)
            if paths.shape[1:] != mean_path.shape:
                raise ValueError(f"'{letter}' {method}: noise-free paths {paths.shape} do not cover the "
                                 f"data's {length} steps")
            lengths = path_length(paths)
            errors = np.linalg.norm(paths - mean_path, axis=-1).mean(axis=1)  # (S,)
            rows.append({"letter": letter, "method": method,
                         "rollout_path_length": float(lengths.mean()),
                         "rollout_path_length_min": float(lengths.min()),
                         "rollout_path_length_max": float(lengths.max()),
                         "data_path_length": data_length,
                         "path_length_ratio": float((lengths / data_length).mean()),
                         "position_error": float(errors.mean()),
                         "position_error_max": float(errors.max()),
                         "data_spread": data_spread,
                         "end_point_error": float(np.linalg.norm(paths[:, -1] - mean_path[-1], axis=-1).mean())})
    return rows


def check_space(space: str) -> None:
    """ValueError unless ``space`` is one of :data:`~latentpi_lite.experiments.letters.job.SPACES`."""
    if space not in SPACES:
        raise ValueError(f"space must be one of {SPACES}, got {space!r}")


def curve_table(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """Long-form rows behind one figure, per step: mean, std (ddof=1), geometric mean and count
    over seeds, and the mean of the squared-bias term (``bias_mean``; at sigma = 0, where the
    rollouts have no spread, the distance is this bias plus the data's own spread)."""
    check_space(space)
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                values = results.curves[(space, letter, kind, method)]      # (S, L, T)
                n_seeds = values.shape[0]
                mean = values.mean(axis=0)
                std = values.std(axis=0, ddof=1) if n_seeds > 1 else np.full_like(mean, np.nan)
                geometric = np.exp(np.log(np.maximum(values, 1e-12)).mean(axis=0))
                bias = results.bias.get((space, letter, kind, method))
                bias_mean = bias.mean(axis=0) if bias is not None else np.full_like(mean, np.nan)
                for level_index, level in enumerate(results.levels[kind]):
                    for step in range(values.shape[2]):
                        rows.append({
                            "space": space, "letter": letter, "noise_kind": kind,
                            "noise_level": float(level), "method": method, "step": step,
                            "mean": mean[level_index, step], "std": std[level_index, step],
                            "geometric_mean": geometric[level_index, step],
                            "bias_mean": bias_mean[level_index, step], "n_seeds": n_seeds})
    return rows


def mean_over_time(results: Fig2Results, space: str, letter: str, kind: str, method: str) -> np.ndarray:
    """``(n_seeds, n_levels)``: each model's Frechet distance averaged over the letter's steps."""
    return np.nanmean(results.curves[(space, letter, kind, method)], axis=2)


def compare_heads(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """PI against P per letter, noise kind and level (the paper's claim: PI lies below P).

    Per row: the mean-over-time distance of each head (mean over seeds), ``p_minus_pi`` with the
    verdicts' 95 % interval over seeds (:func:`latentpi_lite.core.intervals.welch_difference`: Welch,
    Hsu's degrees of freedom, no binomial floor — distances, not success rates; the interval the
    report judges claim 5 with; positive = PI closer to the data), ``fraction_steps_pi_below``
    (steps where PI's seed-mean curve is below P's) and ``verdict`` of the claim "P - PI > 0"
    (:func:`latentpi_lite.experiments.claim_rule.claim_verdict`). Needs >= 2 seeds per head.
    """
    check_space(space)
    missing = [method for method in ("latent_pi", "latent_p") if method not in results.methods]
    if missing:
        raise ValueError(f"compare_heads needs both heads; missing {missing}")
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            pi_over_time = mean_over_time(results, space, letter, kind, "latent_pi")   # (S, L)
            p_over_time = mean_over_time(results, space, letter, kind, "latent_p")
            pi_curve = results.curves[(space, letter, kind, "latent_pi")].mean(axis=0)  # (L, T)
            p_curve = results.curves[(space, letter, kind, "latent_p")].mean(axis=0)
            for level_index, level in enumerate(results.levels[kind]):
                difference = intervals.welch_difference(p_over_time[:, level_index], pi_over_time[:, level_index])
                valid = np.isfinite(pi_curve[level_index]) & np.isfinite(p_curve[level_index])
                rows.append({
                    "space": space, "letter": letter, "noise_kind": kind, "noise_level": float(level),
                    "pi_mean_over_time": float(pi_over_time[:, level_index].mean()),
                    "p_mean_over_time": float(p_over_time[:, level_index].mean()),
                    "p_minus_pi": difference["mean_diff"],
                    "ci_low": difference["ci_low"], "ci_high": difference["ci_high"],
                    "fraction_steps_pi_below": float(np.mean(
                        pi_curve[level_index][valid] < p_curve[level_index][valid])),
                    "verdict": claim_rule.claim_verdict(difference, direction="greater"),
                })
    return rows


def noise_growth(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """Per letter, kind and head: mean-over-time distance (mean over seeds) at each level.

    ``largest_over_zero`` is the ratio of the largest level's value to the zero level's.
    """
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                per_level = mean_over_time(results, space, letter, kind, method).mean(axis=0)
                rows.append({"space": space, "letter": letter, "noise_kind": kind, "method": method,
                             "by_level": per_level.tolist(),
                             "largest_over_zero": float(per_level[-1] / per_level[0])})
    return rows


def stress_growth(results: Fig2Results, space: str) -> list[dict[str, Any]]:
    """Per letter, kind and head: the mean-over-time distance (mean over seeds) without noise, at
    the grid's largest level and at the stress level, and ``stress_over_zero``, their ratio."""
    check_space(space)
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                per_level = mean_over_time(results, space, letter, kind, method).mean(axis=0)
                stress = float(results.stress[(space, letter, kind, method)].mean())
                rows.append({"space": space, "letter": letter, "noise_kind": kind, "method": method,
                             "zero": float(per_level[0]), "largest_level": float(per_level[-1]),
                             "stress_level": results.stress_levels[kind], "stress": stress,
                             "stress_over_zero": stress / float(per_level[0])})
    return rows


def spread_growth(results: Fig2Results) -> list[dict[str, Any]]:
    """Per letter, kind and head: the rollouts' :func:`positional_spread` at each level (mean over
    seeds), beside the data's. Noise must raise it; the Frechet distance need not rise with it
    (its covariance term falls while the rollouts' spread is below the data's)."""
    rows = []
    for letter in results.letters:
        for kind in NOISE_KINDS:
            for method in results.methods:
                rows.append({"letter": letter, "noise_kind": kind, "method": method,
                             "by_level": results.spreads[(letter, kind, method)].mean(axis=0).tolist(),
                             "data_spread": results.data_spreads[letter]})
    return rows
