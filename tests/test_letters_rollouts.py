"""Letter rollouts under observation and plant noise, per-step Frechet curves, the Fig. 2 job.

Rollouts are checked against a policy loop written out here by hand and against the noise draws
of :func:`letters_rollouts.rollout_noise`; the Frechet curves against per-step calls of
:func:`metrics.gaussian_frechet_distance`; the job function runs at tiny sizes through the sweep
runner. Models are small and untrained (or trained for one epoch): the mechanics, not the skill,
are under test here.
"""

from __future__ import annotations

import csv
import dataclasses
import functools

import numpy as np
import pytest
import torch

from latentpi_lite import config
from latentpi_lite.context import RunContext
from latentpi_lite.runner import sweep
from latentpi_lite.runner.jobs import job_key
from latentpi_lite.experiments.letters import figures as exl
from latentpi_lite.experiments.letters import stats as letters_stats
from latentpi_lite.experiments.letters import settings as letters_settings
from latentpi_lite.experiments.letters import job as letters_job
from latentpi_lite.tasks.letters import (
    preprocessing as letters_prep, reading as letters_reading, rollouts as letters_rollouts
)
from latentpi_lite.core import metrics
from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.policy import SkillPolicy


@pytest.fixture(scope="module")
def sequences() -> letters_prep.LetterSequences:
    dataset = letters_reading.load_character_trajectories()
    return letters_prep.to_padded_sequences(dataset, ("a", "o"))


@pytest.fixture(scope="module")
def model(sequences) -> SwitchingSkillModel:
    config.set_seed(3)
    cfg = ModelConfig(obs_dim=sequences.obs_dim, act_dim=3, head="pi", latent_dim=4, n_skills=3,
                      integral_window=3, encoder_hidden=(16,), decoder_hidden=(8,), use_lstm=True,
                      lstm_hidden=8)
    model = SwitchingSkillModel(cfg)
    model.normalizer.fit(torch.as_tensor(sequences.observations, dtype=torch.float32),
                         torch.as_tensor(sequences.mask))
    return model.eval()


def _one_hot(sequences, letter, n):
    code = np.zeros((n, len(sequences.letter_key)))
    code[:, sequences.letter_key.index(letter)] = 1.0
    return code


def _hand_loop(model, sequences, letter, n_steps, n_rollouts, obs_add=None, plant_add=None):
    """The dynamics of letters_rollouts.rollout_letter, one rollout step at a time, written out plainly."""
    policy = SkillPolicy(model)
    policy.reset(n_rollouts)
    position = np.zeros((n_rollouts, 3))
    positions, seen_all = [position.copy()], []
    for step in range(n_steps):
        seen = sequences.position_scale.normalise(position)
        if obs_add is not None:
            seen = seen + obs_add[:, step]
        observation = np.concatenate([seen, _one_hot(sequences, letter, n_rollouts)], axis=1)
        seen_all.append(observation)
        action = policy.act(observation)
        if step + 1 < n_steps:
            if plant_add is not None:
                action = action + plant_add[:, step]
            position = position + sequences.action_scale.denormalise(action)
            positions.append(position.copy())
    return np.stack(positions, axis=1), np.stack(seen_all, axis=1)


# ---------------------------------------------------------------------------------- rollouts

def test_zero_noise_is_deterministic_identical_across_the_batch_and_equals_a_hand_loop(model, sequences):
    first = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "o", 30, n_rollouts=3, seed=5)
    again = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "o", 30, n_rollouts=3, seed=99)
    np.testing.assert_array_equal(first.positions, again.positions)     # no noise: seed irrelevant
    # rows of one batch agree up to float32 rounding (on some CPUs the batched matmul rounds rows
    # differently: 1.8e-7 here, an AMD EPYC)
    np.testing.assert_allclose(first.positions[0], first.positions[2], rtol=0, atol=1e-5)
    by_hand, seen = _hand_loop(model, sequences, "o", 30, 3)
    np.testing.assert_allclose(first.positions, by_hand, rtol=0, atol=1e-9)
    np.testing.assert_allclose(first.observations, seen, rtol=0, atol=1e-12)
    assert first.positions.shape == (3, 30, 3) and first.latents.shape == (3, 30, 4)
    assert np.all(first.positions[:, 0] == 0.0)                     # the data's start state
    assert np.abs(first.positions[0, -1]).max() > 1e-3              # the pen moved


def test_plant_noise_changes_only_the_plant(model, sequences):
    sigma, seed, n, steps = 0.3, (7, 1), 4, 25
    rollouts = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "a", steps, n_rollouts=n,
                                      plant_noise_std=sigma, seed=seed)
    _, eta = letters_rollouts.rollout_noise(seed, n, steps)
    # The model saw the (noisy) plant state exactly, with no observation noise.
    clean_view = sequences.position_scale.normalise(rollouts.positions)
    np.testing.assert_allclose(rollouts.observations[..., :3], clean_view, atol=1e-12)
    # The plant moved by the commanded displacement plus sigma * eta in normalised action units.
    moved = np.diff(rollouts.positions, axis=1)
    commanded = sequences.action_scale.denormalise(rollouts.actions[:, :-1])
    np.testing.assert_allclose(moved - commanded, sequences.action_scale.half_range * sigma * eta[:, :-1],
                               atol=1e-9)
    by_hand, _ = _hand_loop(model, sequences, "a", steps, n, plant_add=sigma * eta)
    np.testing.assert_allclose(rollouts.positions, by_hand, atol=1e-9)
    assert not np.allclose(rollouts.positions[0], rollouts.positions[1])


def test_observation_noise_changes_only_what_the_model_sees(model, sequences):
    sigma, seed, n, steps = 0.2, 11, 4, 25
    rollouts = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "a", steps, n_rollouts=n,
                                      obs_noise_std=sigma, seed=seed)
    eps, _ = letters_rollouts.rollout_noise(seed, n, steps)
    np.testing.assert_allclose(
        rollouts.observations[..., :3] - sequences.position_scale.normalise(rollouts.positions),
        sigma * eps, atol=1e-9)
    np.testing.assert_array_equal(rollouts.observations[..., 3:], np.broadcast_to(
        _one_hot(sequences, "a", n)[:, None], (n, steps, 2)))
    # The plant applies the commanded displacement exactly.
    np.testing.assert_allclose(np.diff(rollouts.positions, axis=1),
                               sequences.action_scale.denormalise(rollouts.actions[:, :-1]), atol=1e-9)
    by_hand, _ = _hand_loop(model, sequences, "a", steps, n, obs_add=sigma * eps)
    np.testing.assert_allclose(rollouts.positions, by_hand, atol=1e-9)


def test_mixed_levels_in_one_batch_do_not_interact(model, sequences):
    clean = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "o", 20, n_rollouts=2)
    mixed = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "o", 20,
                                   obs_noise_std=np.array([0.0, 0.5, 0.0, 0.0]),
                                   plant_noise_std=np.array([0.0, 0.0, 0.0, 0.3]), seed=4)
    # Noise-free rows of a batch behave as if alone; noisy rows do not.
    np.testing.assert_allclose(mixed.positions[[0, 2]], clean.positions, atol=1e-9)
    assert not np.allclose(mixed.positions[1], clean.positions[0])
    assert not np.allclose(mixed.positions[3], clean.positions[0])
    picked = mixed.where(np.array([False, True, False, True]))
    assert picked.obs_noise_std.tolist() == [0.5, 0.0] and picked.plant_noise_std.tolist() == [0.0, 0.3]
    with pytest.raises(ValueError, match="bool array"):
        mixed.where(np.array([1, 0, 1, 0]))


def test_rollout_latents_match_whole_sequence_encoding(model, sequences):
    rollouts = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "a", 40, n_rollouts=2,
                                      obs_noise_std=0.1, seed=0)
    encoded = model.predict(rollouts.observations)["latent"].numpy()
    np.testing.assert_allclose(rollouts.latents, encoded, atol=1e-5)
    data = letters_rollouts.data_latents(model, sequences)
    assert data.shape == (len(sequences), sequences.max_length, 4)
    assert np.all(data[~sequences.mask] == 0)
    clean = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "a", 5, n_rollouts=1)
    first_a = np.flatnonzero(sequences.labels == 0)[0]
    np.testing.assert_allclose(clean.latents[0, 0], data[first_a, 0], atol=1e-5)   # same start


def test_rollout_noise_is_seeded_and_kinds_are_separate_streams():
    eps, eta = letters_rollouts.rollout_noise((1, 2), 3, 4)
    eps2, eta2 = letters_rollouts.rollout_noise((1, 2), 3, 4)
    np.testing.assert_array_equal(eps, eps2)
    np.testing.assert_array_equal(eta, eta2)
    rng = np.random.default_rng((1, 2))
    np.testing.assert_array_equal(eps, rng.standard_normal((3, 4, 3)))
    np.testing.assert_array_equal(eta, rng.standard_normal((3, 4, 3)))
    assert not np.allclose(eps, letters_rollouts.rollout_noise((1, 3), 3, 4)[0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(letter="z", n_steps=5, n_rollouts=2), "letter 'z'"),
    (dict(letter="a", n_steps=0, n_rollouts=2), "n_steps"),
    (dict(letter="a", n_steps=5), "give n_rollouts"),
    (dict(letter="a", n_steps=5, obs_noise_std=np.zeros(3), n_rollouts=2), r"shape \(2,\)"),
    (dict(letter="a", n_steps=5, plant_noise_std=-0.1, n_rollouts=2), ">= 0"),
    (dict(letter="a", n_steps=5, obs_noise_std=np.nan, n_rollouts=2), "finite"),
])
def test_bad_rollout_arguments_raise(model, sequences, kwargs, match):
    with pytest.raises(ValueError, match=match):
        letters_rollouts.rollout_letter(SkillPolicy(model), sequences, **kwargs)


def test_a_model_for_other_observations_or_not_a_policy_is_refused(model, sequences):
    with pytest.raises(ValueError, match="SkillPolicy"):
        letters_rollouts.rollout_letter(model, sequences, "a", 3, n_rollouts=2)
    other = SwitchingSkillModel(ModelConfig(obs_dim=6, act_dim=3, latent_dim=2, n_skills=2,
                                            encoder_hidden=(4,), decoder_hidden=(4,)))
    with pytest.raises(ValueError, match="obs_dim=6"):
        letters_rollouts.rollout_letter(SkillPolicy(other), sequences, "a", 3, n_rollouts=2)


# ------------------------------------------------------------------------------ Frechet curves

def test_frechet_curves_equal_per_step_brute_force_and_vanish_on_the_data(model, sequences):
    steps = 30
    rollouts = letters_rollouts.rollout_letter(SkillPolicy(model), sequences, "o", steps, n_rollouts=6,
                                      obs_noise_std=0.2, plant_noise_std=0.3, seed=1)
    data = letters_rollouts.data_latents(model, sequences)
    curves = letters_rollouts.frechet_curves(rollouts, sequences, data)
    assert curves["latent"].shape == curves["position"].shape == (steps,)
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index("o"))
    for step in (1, 12, 29):
        expected_latent = metrics.gaussian_frechet_distance(rollouts.latents[:, step], data[rows, step])
        expected_position = metrics.gaussian_frechet_distance(rollouts.positions[:, step],
                                                              sequences.positions[rows, step])
        assert curves["latent"][step] == pytest.approx(expected_latent, rel=1e-6, abs=1e-9)
        assert curves["position"][step] == pytest.approx(expected_position, rel=1e-6, abs=1e-9)
    # The data's own positions, posing as rollouts, are at distance 0 from the data.
    as_rollouts = dataclasses.replace(rollouts, positions=sequences.positions[rows[:40], :steps],
                                      latents=data[rows[:40], :steps])
    own = letters_rollouts.frechet_curves(as_rollouts, dataclasses.replace(sequences, labels=np.where(
        np.isin(np.arange(len(sequences)), rows[:40]), sequences.labels, 0)), data)
    np.testing.assert_allclose(own["position"][1:], 0.0, atol=1e-6)
    np.testing.assert_allclose(own["latent"][1:], 0.0, atol=1e-6)


def test_frechet_curves_are_nan_beyond_the_data_and_check_shapes(model, sequences):
    length_o = int(sequences.lengths[sequences.labels == 1].max())
    padded = letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), ("a", "o"),
                                         pad_to=length_o + 25)
    steps = length_o + 25
    rollouts = letters_rollouts.rollout_letter(SkillPolicy(model), padded, "o", steps, n_rollouts=3,
                                      plant_noise_std=0.1, seed=0)
    curves = letters_rollouts.frechet_curves(rollouts, padded, letters_rollouts.data_latents(model, padded))
    assert np.all(np.isfinite(curves["position"][:length_o]))
    assert np.all(np.isnan(curves["position"][length_o:]))
    assert np.all(np.isnan(curves["latent"][length_o:]))
    with pytest.raises(ValueError, match="latent dims differ"):
        letters_rollouts.frechet_curves(rollouts, padded, np.zeros((len(padded), padded.max_length, 7)))
    with pytest.raises(ValueError, match="does not match"):
        letters_rollouts.frechet_curves(rollouts, padded, np.zeros((3, padded.max_length, 4)))
    with pytest.raises(ValueError, match="only"):
        letters_rollouts.frechet_curves(rollouts, sequences, letters_rollouts.data_latents(model, sequences))


# ------------------------------------------------------------------------ the job and Fig. 2

TINY = {"letters": ("a", "o"), "observation_levels": (0.05, 0.2), "plant_levels": (0.1, 0.4), "n_rollouts": 4,
        "seeds": (0, 1), "model.latent_dim": 3, "model.n_skills": 2, "model.integral_window": 2,
        "model.encoder_hidden": (8,), "model.lstm_hidden": 8, "model.decoder_hidden": (8,),
        "train.max_epochs": 1, "train.patience": 1}


def test_settings_validate_and_levels_start_at_zero():
    settings = letters_settings.fig2_settings("quick", TINY)
    assert settings.levels("plant") == (0.0, 0.1, 0.4)
    with pytest.raises(ValueError, match="strictly increasing"):
        letters_settings.Fig2Settings(observation_levels=(0.2, 0.1))
    with pytest.raises(ValueError, match="positive"):
        letters_settings.Fig2Settings(plant_levels=(0.0, 0.1))
    with pytest.raises(ValueError, match="n_rollouts"):
        letters_settings.Fig2Settings(n_rollouts=1)
    with pytest.raises(ValueError, match="noise kind"):
        settings.levels("sensor")
    with pytest.raises(ValueError, match="kl_latent_weight"):
        letters_settings.fig2_settings("quick", {"model.kl_latent_weight": -1.0})
    with pytest.raises(ValueError, match="decoder_std_floor"):
        letters_settings.fig2_settings("quick", {"model.decoder_std_floor": 0.0})
    with pytest.raises(ValueError, match="use_lstm"):
        letters_settings.fig2_settings("quick", {"model.use_lstm": False})
    with pytest.raises(ValueError, match="reset_window_on_switch"):
        letters_settings.Fig2Settings(reset_window_on_switch=1)
    with pytest.raises(ValueError, match="plant_stress_level must be a finite float above the grid's largest"):
        letters_settings.Fig2Settings(plant_levels=(0.1, 0.5), plant_stress_level=0.5)
    assert settings.stress_level("observation") == 1.0 and settings.stress_level("plant") == 1.0
    changed = letters_settings.fig2_settings("quick", {**TINY, "model.kl_latent_weight": 0.5})
    assert job_key(exl.fig2_jobs(changed)[0]) != job_key(exl.fig2_jobs(settings)[0])
    jobs = exl.fig2_jobs(settings)
    assert [(job.method, job.seed) for job in jobs] == [("latent_p", 0), ("latent_p", 1),
                                                        ("latent_pi", 0), ("latent_pi", 1)]
    assert len({job_key(job) for job in jobs}) == 4


def test_job_function_through_the_sweep_runner_and_the_written_files(tmp_path):
    settings = letters_settings.fig2_settings("quick", TINY)
    ctx = RunContext("quick", tmp_path / "figures", tmp_path / "results", command="test")
    records = exl.run_fig2_jobs(settings, ctx, progress=False)
    assert records.n_computed == 4
    # The letter settings reach the model: categorical letter code, KL weight, decoder floor.
    trained = records[0]["result"]["training"]["model_config"]
    assert (trained["categorical_obs_dims"], trained["kl_latent_weight"], trained["decoder_std_floor"]) == (
        2, settings.model.kl_latent_weight, settings.model.decoder_std_floor)
    again = exl.run_fig2_jobs(settings, ctx, progress=False)
    assert again.n_computed == 0 and again.n_cached == 4
    assert [r["result"] for r in again] == [r["result"] for r in records]

    results = letters_stats.collect_fig2(list(records))
    length_a = int(letters_reading.load_character_trajectories().select("a").lengths.max())
    length_o = int(letters_reading.load_character_trajectories().select("o").lengths.max())
    curve = results.curves[("latent", "a", "plant", "latent_pi")]
    assert curve.shape == (2, 3, length_a)
    assert np.all(np.isfinite(curve))
    assert results.examples[("o", "observation", "latent_p")].shape[:2] == (3, letters_job.N_EXAMPLE_ROLLOUTS)
    # The squared-bias term is part of each distance (the covariance term is >= 0): at sigma = 0 it
    # is what says how far the one deterministic path is.
    for space in letters_job.SPACES:
        bias = results.bias[(space, "a", "plant", "latent_pi")]
        assert bias.shape == curve.shape and np.all(bias <= results.curves[(space, "a", "plant", "latent_pi")] + 1e-6)
    # The kept parameters and the validation curves are recorded with each job.
    training = records[0]["result"]["training"]
    assert training["selection"]["rule"] == "rollout" and len(training["val_terms"]["elbo"]) == training["n_epochs"]
    # Noise-free rollouts are identical up to rounding (spread ~1e-12); noisy ones are not; the data's spread is theirs.
    spread = results.spreads[("a", "plant", "latent_pi")]
    assert spread.shape == (2, 3) and np.all(spread[:, 0] < 1e-9) and np.all(spread[:, 1:] > 0)   # rounding only
    rows_a = np.flatnonzero(results_sequences_labels() == 0)
    assert results.data_spreads["a"] == pytest.approx(letters_job.positional_spread(
        letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), ("a", "o")).positions[
            rows_a, :length_a]))
    # One stress level per kind, off the figure: a mean-over-time distance per seed, in both spaces.
    assert results.stress_levels == {"observation": 1.0, "plant": 1.0}
    for space in letters_job.SPACES:
        stress = results.stress[(space, "a", "plant", "latent_pi")]
        assert stress.shape == (2,) and np.all(np.isfinite(stress)) and np.all(stress > 0)
        rows = letters_stats.stress_growth(results, space)
        assert len(rows) == 2 * 2 * 2                               # letters x kinds x heads
        row = next(r for r in rows if (r["letter"], r["noise_kind"], r["method"]) == ("a", "plant", "latent_pi"))
        assert row["stress"] == pytest.approx(stress.mean())
        assert row["zero"] == pytest.approx(np.nanmean(results.curves[(space, "a", "plant", "latent_pi")][:, 0], 1).mean())
        assert row["stress_over_zero"] == pytest.approx(row["stress"] / row["zero"])
    # Level 0 is one run shared by both rows.
    for space in letters_job.SPACES:
        np.testing.assert_array_equal(results.curves[(space, "o", "observation", "latent_p")][:, 0],
                                      results.curves[(space, "o", "plant", "latent_p")][:, 0])
    # Same seed -> same numbers: rerun one job outside the cache.
    job = exl.fig2_jobs(settings)[0]
    rerun = sweep.run_jobs([job], functools.partial(letters_job.letter_job, results_dir=tmp_path / "fresh"),
                           results_dir=tmp_path / "fresh", progress=False)
    assert rerun[0]["result"]["letters"] == records[0]["result"]["letters"]

    written = exl.write_fig2_files(results, ctx)
    names = sorted(path.name for path in written)
    assert names == sorted(["fig2_frechet.png", "fig2_frechet.csv", "fig2_frechet_position.png",
                            "fig2_frechet_position.csv", "fig2_frechet_summary.csv",
                            "fig2_frechet_difference.png", "fig2_frechet_position_difference.png",
                            "fig2_writing_extent.csv", "fig2_legibility.csv", "fig2_legibility.md",
                            "fig2_generated.npz", "fig2_validation.png", "05_data_letters.png",
                            "05_letter_examples.png"])
    # What was written, saved: one noise-free letter per head x letter x seed, x-y, NaN after its end.
    generated = np.load([p for p in written if p.name == "fig2_generated.npz"][0])
    assert generated["positions"].shape == (2 * 2 * 2, max(length_a, length_o), 2)
    assert sorted(set(generated["head"])) == ["latent_p", "latent_pi"] and set(generated["seed"]) == {0, 1}
    row_o = np.flatnonzero((generated["letter"] == "o") & (generated["head"] == "latent_pi"))[0]
    np.testing.assert_allclose(generated["positions"][row_o, :length_o],
                               results.noise_free_paths[("o", "latent_pi")][0, :, :2])
    assert np.all(np.isnan(generated["positions"][row_o, length_o:]))
    with open([p for p in written if p.name == "fig2_legibility.csv"][0]) as handle:
        legibility = list(csv.DictReader(handle))
    deployed = [r for r in legibility if r["variant"] == "deployed"]
    assert len(deployed) == 8 and all(float(r["shape_error"]) >= 0 for r in deployed)
    # The PI head's letters under the other window convention are rows of their own, labelled.
    ablation = [r for r in legibility if r["variant"] != "deployed"]
    assert len(ablation) == 4 and {r["method"] for r in ablation} == {"latent_pi"}
    assert ablation[0]["variant"] == "ablation: window not reset"
    for path in written:
        assert path.is_file() and path.with_name(path.name + ".provenance.json").is_file()
    with open([p for p in written if p.name == "fig2_frechet.csv"][0]) as handle:
        rows = list(csv.DictReader(handle))
    expected_rows = sum(2 * 2 * 3 * int(results.curves[("latent", letter, "plant", "latent_p")].shape[2])
                        for letter in results.letters)
    assert len(rows) == expected_rows
    row = next(r for r in rows if r["letter"] == "a" and r["noise_kind"] == "plant"
               and r["method"] == "latent_pi" and float(r["noise_level"]) == 0.4 and r["step"] == "10")
    values = curve[:, 2, 10]
    assert float(row["mean"]) == pytest.approx(values.mean(), rel=1e-5)
    assert float(row["std"]) == pytest.approx(values.std(ddof=1), rel=1e-5)

    # The reproduce stage reads the same cache (nothing recomputed) and writes the same files.
    from latentpi_lite.pipeline import reproduce

    assert reproduce.stage_functions()["fig2"] is exl.fig2
    staged = exl.fig2(ctx, settings=settings, progress=False)
    assert sorted(path.name for path in staged.files) == names
    assert {record["key"] for record in staged.records[letters_job.EXPERIMENT]} == {record["key"] for record in records}


def results_sequences_labels():
    return letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), ("a", "o")).labels


def test_positional_spread_is_the_mean_trace_of_per_step_covariances():
    rng = np.random.default_rng(0)
    paths = rng.normal(size=(5, 4, 3)) * np.array([1.0, 2.0, 3.0])
    by_hand = np.mean([np.trace(np.cov(paths[:, t].T)) for t in range(4)])
    assert letters_job.positional_spread(paths) == pytest.approx(by_hand)
    assert letters_job.positional_spread(np.repeat(paths[:1], 3, axis=0)) == 0.0
    with pytest.raises(ValueError, match=r"\(1, 4, 3\)"):
        letters_job.positional_spread(paths[:1])


def _synthetic_results(pi_scale: float, p_scale: float) -> letters_stats.Fig2Results:
    rng = np.random.default_rng(0)
    levels = {"observation": np.array([0.0, 0.1]), "plant": np.array([0.0, 0.2])}
    curves = {}
    for space in letters_job.SPACES:
        for kind in letters_settings.NOISE_KINDS:
            for method, scale in (("latent_pi", pi_scale), ("latent_p", p_scale)):
                curves[(space, "a", kind, method)] = scale * (1 + 0.01 * rng.random((3, 2, 10)))
    return letters_stats.Fig2Results(letters=("a",), methods=("latent_pi", "latent_p"), levels=levels,
                           seeds={"latent_pi": (0, 1, 2), "latent_p": (0, 1, 2)}, curves=curves,
                           examples={})


def test_compare_heads_reads_the_numbers_not_a_verdict():
    closer = letters_stats.compare_heads(_synthetic_results(pi_scale=1.0, p_scale=2.0), "latent")
    assert len(closer) == 4
    for row in closer:
        assert row["verdict"] == "reproduced" and row["fraction_steps_pi_below"] == 1.0
        assert row["p_minus_pi"] == pytest.approx(row["p_mean_over_time"] - row["pi_mean_over_time"])
        assert row["ci_low"] <= row["p_minus_pi"] <= row["ci_high"]
    farther = letters_stats.compare_heads(_synthetic_results(pi_scale=2.0, p_scale=1.0), "position")
    assert all(row["verdict"] == "not reproduced" and row["fraction_steps_pi_below"] == 0.0
               for row in farther)
    growth = letters_stats.noise_growth(_synthetic_results(1.0, 2.0), "latent")
    assert all(row["largest_over_zero"] == pytest.approx(1.0, abs=0.02) for row in growth)
    with pytest.raises(ValueError, match="space"):
        letters_stats.compare_heads(_synthetic_results(1.0, 2.0), "velocity")


def test_writing_extent_against_hand_computed_paths(sequences):
    """A shifted mean path is off by the shift at every step; a half-scale one writes half."""
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index("a"))
    length = int(sequences.lengths[rows].max())
    mean_path = sequences.positions[rows, :length].mean(axis=0)
    shifted = mean_path + np.array([3.0, 4.0, 0.0])                  # 5 units away at every step
    halved = 0.5 * mean_path
    results = letters_stats.Fig2Results(
        letters=("a",), methods=("latent_pi", "latent_p"), levels={}, seeds={}, curves={}, examples={},
        noise_free_paths={("a", "latent_pi"): np.stack([shifted, shifted]),
                          ("a", "latent_p"): np.stack([mean_path, halved])})
    by_method = {row["method"]: row for row in letters_stats.writing_extent(results, sequences)}
    data_lengths = [np.linalg.norm(np.diff(sequences.positions[r, :length], axis=0), axis=1).sum()
                    for r in rows]
    spread = np.mean([np.linalg.norm(sequences.positions[r, t] - mean_path[t])
                      for r in rows for t in range(length)])
    pi, p = by_method["latent_pi"], by_method["latent_p"]
    assert pi["data_path_length"] == pytest.approx(np.mean(data_lengths))
    assert pi["data_spread"] == pytest.approx(spread) and p["data_spread"] == pytest.approx(spread)
    assert pi["position_error"] == pytest.approx(5.0) and pi["position_error_max"] == pytest.approx(5.0)
    assert pi["end_point_error"] == pytest.approx(5.0)
    mean_length = np.linalg.norm(np.diff(mean_path, axis=0), axis=1).sum()
    assert pi["path_length_ratio"] == pytest.approx(mean_length / np.mean(data_lengths))
    assert p["path_length_ratio"] == pytest.approx(0.75 * mean_length / np.mean(data_lengths))
    half_error = np.linalg.norm(0.5 * mean_path, axis=1).mean()
    assert p["position_error"] == pytest.approx(half_error / 2)
    assert p["position_error_max"] == pytest.approx(half_error)
    assert p["rollout_path_length_min"] == pytest.approx(mean_length / 2)
    short = dataclasses.replace(results, noise_free_paths={
        ("a", "latent_pi"): shifted[None, :-1], ("a", "latent_p"): mean_path[None]})
    with pytest.raises(ValueError, match="do not cover"):
        letters_stats.writing_extent(short, sequences)


def _data_units_per_inch(axis) -> tuple[float, float]:
    """(x, y) data units per inch of a drawn axis box."""
    axis.figure.canvas.draw()
    box = axis.get_window_extent().transformed(axis.figure.dpi_scale_trans.inverted())
    (x0, x1), (y0, y1) = axis.get_xlim(), axis.get_ylim()
    return (x1 - x0) / box.width, (y1 - y0) / box.height


def test_letter_figures_share_one_scale_with_labelled_axes(sequences):
    """05_data_letters.png and 05_letter_examples.png: every panel at the same data units per inch
    in x and y (equal aspect), axes labelled in data units, and the noise-free rollouts and data
    inside each column's window; a noisy rollout that leaves it is said so in the panel's title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = exl.plot_data_letters(sequences)
    scales = np.array([_data_units_per_inch(axis) for axis in figure.axes if axis.lines])
    assert scales.shape == (2, 2)                              # two letters (a, o) x (x, y)
    np.testing.assert_allclose(scales, scales[0, 0], rtol=0.02)
    assert figure.axes[0].get_ylabel() == "y (data units)" and figure.axes[0].get_xlabel() == "x (data units)"
    plt.close(figure)

    rows = {letter: np.flatnonzero(sequences.labels == sequences.letter_key.index(letter)) for letter in ("a", "o")}
    first = {letter: sequences.positions[r[0], :sequences.lengths[r[0]]] for letter, r in rows.items()}
    far = {letter: path + np.linspace(0, 500, len(path))[:, None] for letter, path in first.items()}
    examples = {}
    for letter in ("a", "o"):
        for kind in letters_settings.NOISE_KINDS:
            for method in ("latent_pi", "latent_p"):
                noisy = far[letter] if (letter, kind, method) == ("o", "plant", "latent_p") else first[letter]
                examples[(letter, kind, method)] = np.stack([np.stack([first[letter]] * letters_job.N_EXAMPLE_ROLLOUTS),
                                                             np.stack([noisy] * letters_job.N_EXAMPLE_ROLLOUTS)])
    results = letters_stats.Fig2Results(letters=("a", "o"), methods=("latent_pi", "latent_p"),
                              levels={kind: np.array([0.0, 0.1]) for kind in letters_settings.NOISE_KINDS},
                              seeds={"latent_pi": (0,), "latent_p": (0,)}, curves={}, examples=examples)
    figure = exl.plot_letter_examples(results, sequences)
    axes = np.array(figure.axes[:6]).reshape(3, 2)
    scales = np.array([_data_units_per_inch(axis) for axis in axes.flat])
    np.testing.assert_allclose(scales, scales[0, 0], rtol=0.02)
    for column in range(2):                                    # one window per letter, every row
        assert len({axis.get_xlim() for axis in axes[:, column]}) == 1
        assert len({axis.get_ylim() for axis in axes[:, column]}) == 1
    assert [axis.get_xlabel() for axis in axes[-1]] == ["x (data units)"] * 2
    assert [axes[row, 0].get_ylabel() for row in range(3)] == ["y (data units)"] * 3
    titles = [axis.get_title() for axis in axes[1:].flat]
    assert ["units away" in title for title in titles] == [False, False, False, True]
    plt.close(figure)
