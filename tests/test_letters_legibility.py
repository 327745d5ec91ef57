"""Legibility of written letters, the whitened (comparable) latent Frechet distance, and the
rollout selection rule of the letter models.

The classifier is checked on the data itself (held-out accuracy, invariances); the whitening on
synthetic latents (a rescaled or linearly mixed latent gives the same distance); the selection
rule on a tiny model trained for a few epochs: the mechanics, not the skill.
"""

from __future__ import annotations

import numpy as np
import pytest

from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig
from latentpi_lite.experiments.letters import training as letters_training
from latentpi_lite.tasks.letters import (
    legibility, preprocessing as letters_prep, reading as letters_reading, rollouts as letters_rollouts
)
from latentpi_lite.tasks.letters import legibility


@pytest.fixture(scope="module")
def sequences() -> letters_prep.LetterSequences:
    return letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), letters_reading.PAPER_LETTERS)


# ------------------------------------------------------------------------------ the classifier

def test_resample_path_drops_nan_padding_and_keeps_the_ends():
    path = np.full((12, 3), np.nan)
    path[:5] = np.column_stack([np.arange(5.0), 2 * np.arange(5.0), np.zeros(5)])
    points = legibility.resample_path(path, n_points=9)
    assert points.shape == (9, 2)
    np.testing.assert_allclose(points[0], [0, 0])
    np.testing.assert_allclose(points[-1], [4, 8])
    np.testing.assert_allclose(points[4], [2, 4])               # the middle time
    with pytest.raises(ValueError, match="valid steps"):
        legibility.resample_path(np.full((4, 2), np.nan))
    with pytest.raises(ValueError, match="shape"):
        legibility.resample_path(np.zeros(5))


def test_classifier_reads_held_out_data_samples_at_95_percent_or_better(sequences):
    classifier, report = legibility.validated_classifier(sequences)
    assert report["accuracy"] >= 0.95, report
    assert report["n_references"] + report["n_held_out"] == len(sequences)
    assert len(classifier.references) == report["n_references"]
    for letter in letters_reading.PAPER_LETTERS:
        assert 0 < report["data_shape_error"][letter]["median"] <= report["data_shape_error"][letter]["max"]


def test_classification_ignores_where_and_how_big_shape_error_does_not(sequences):
    classifier, _ = legibility.validated_classifier(sequences)
    path = sequences.positions[0, :sequences.lengths[0]]            # an 'a'
    letter = sequences.letter_key[sequences.labels[0]]
    moved = path + np.array([30.0, -12.0, 5.0])
    smaller = path * 0.4
    read, _ = classifier.classify([path, moved, smaller])
    assert list(read) == [letter] * 3
    errors = classifier.shape_error([path, moved, smaller], [letter] * 3)
    assert errors[0] == pytest.approx(errors[1])                    # translation: aligned away
    assert errors[2] > errors[0]                                    # a small letter pays for its size
    assert classifier.size_ratio([smaller], [letter])[0] == pytest.approx(
        0.4 * classifier.size_ratio([path], [letter])[0])
    with pytest.raises(ValueError, match="no reference samples"):
        classifier.shape_error([path], ["z"])


# --------------------------------------------------------------------- the whitened distance

def _fake_rollouts(latents: np.ndarray, positions: np.ndarray, letter: str) -> letters_rollouts.LetterRollouts:
    n, t = latents.shape[:2]
    return letters_rollouts.LetterRollouts(positions=positions, observations=np.zeros((n, t, 7)),
                                  actions=np.zeros((n, t, 3)), latents=latents,
                                  skills=np.zeros((n, t), dtype=np.int64), obs_noise_std=np.zeros(n),
                                  plant_noise_std=np.zeros(n), letter=letter)


def test_whitened_latent_distance_is_invariant_to_a_rescaling_or_mixing_of_the_latent(sequences):
    rng = np.random.default_rng(0)
    n_steps, d = 20, 4
    data = rng.normal(size=(len(sequences), sequences.max_length, d)) * [1.0, 3.0, 0.2, 5.0]
    data = np.where(sequences.mask[..., None], data, 0.0)
    generated = rng.normal(0.3, 1.5, size=(16, n_steps, d))
    positions = rng.normal(size=(16, n_steps, 3))

    def curves(transform):
        whitening = letters_rollouts.latent_whitening(transform(data), sequences.mask)
        return letters_rollouts.frechet_curves(_fake_rollouts(transform(generated), positions, "m"), sequences,
                                      transform(data), whitening=whitening)

    mixing = rng.normal(size=(d, d)) + 3 * np.eye(d)
    reference = curves(lambda z: z)
    for transform in (lambda z: 7.5 * z, lambda z: z @ mixing.T):
        other = curves(transform)
        np.testing.assert_allclose(other["latent"], reference["latent"], rtol=1e-6)
        np.testing.assert_allclose(other["latent_bias"], reference["latent_bias"], rtol=1e-6)
        np.testing.assert_allclose(other["position"], reference["position"])
    # Without the whitening a rescaling by 7.5 scales the squared distance by 7.5^2.
    raw = letters_rollouts.frechet_curves(_fake_rollouts(generated, positions, "m"), sequences, data)
    scaled = letters_rollouts.frechet_curves(_fake_rollouts(7.5 * generated, positions, "m"), sequences, 7.5 * data)
    np.testing.assert_allclose(scaled["latent"], 7.5 ** 2 * raw["latent"], rtol=1e-6)


def test_zero_spread_rollouts_are_bias_plus_the_datas_spread(sequences):
    """Noise-free rollouts are one path repeated: the squared distance is exactly its squared bias
    plus the trace of the data's covariance, which the bias curve separates out."""
    rng = np.random.default_rng(1)
    data = np.where(sequences.mask[..., None], rng.normal(size=(len(sequences), sequences.max_length, 3)), 0.0)
    one_path = np.repeat(rng.normal(size=(1, 15, 3)), 8, axis=0)
    curves = letters_rollouts.frechet_curves(_fake_rollouts(one_path, one_path, "o"), sequences, data)
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index("o"))
    trace = np.array([np.trace(np.cov(data[rows, step], rowvar=False)) for step in range(15)])
    np.testing.assert_allclose(curves["latent"], curves["latent_bias"] + trace, rtol=1e-6)
    expected_bias = ((one_path[0] - data[rows, :15].mean(axis=0)) ** 2).sum(axis=-1)
    np.testing.assert_allclose(curves["latent_bias"], expected_bias, rtol=1e-9)


def test_whitening_floors_directions_the_data_never_varies_in(sequences):
    data = np.zeros((len(sequences), sequences.max_length, 3))
    data[..., 0] = np.random.default_rng(2).normal(size=data.shape[:2])
    whitening = letters_rollouts.latent_whitening(data, sequences.mask)
    assert whitening.n_floored == 2 and np.all(np.isfinite(whitening.matrix))
    with pytest.raises(ValueError, match="do not match"):
        letters_rollouts.latent_whitening(data, sequences.mask[:, :5])


# ----------------------------------------------------------------------- the selection rule

def test_rollout_selection_keeps_the_copy_that_writes_closest_to_the_validation_letters():
    subset = letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), ("a", "o"))
    model_config = ModelConfig(obs_dim=subset.obs_dim, act_dim=3, head="pi", latent_dim=3, n_skills=2,
                               integral_window=2, encoder_hidden=(8,), decoder_hidden=(8,), use_lstm=True,
                               lstm_hidden=8, categorical_obs_dims=2)
    train_config = TrainConfig(max_epochs=3, patience=3, batch_size=32, seed=0, device="cpu", val_fraction=0.2)
    trainer = letters_training.fit_letter_model(model_config, train_config, subset, snapshot_every_epochs=1)
    selection = trainer.selection
    assert selection["rule"] == "rollout" and selection["updates_per_epoch"] == 4
    assert [c["updates"] for c in selection["candidates"]] == ["trainer", 4, 8, 12]
    keys = [(c["n_misread"], c["mean_shape_error"]) for c in selection["candidates"]]
    kept = next(c for c in selection["candidates"] if c["updates"] == selection["kept_updates"])
    assert (kept["n_misread"], kept["mean_shape_error"]) == min(keys)
    # The kept parameters are the ones in the model: they write the kept copy's letters.
    judge = legibility.LetterClassifier.from_sequences(subset, trainer.history.val_indices)
    again = letters_training.writing_score(
        letters_training.noise_free_letters(trainer.policy(True), subset), judge)
    assert again["mean_shape_error"] == pytest.approx(kept["mean_shape_error"])
    with pytest.raises(ValueError, match="selection"):
        letters_training.fit_letter_model(model_config, train_config, subset, selection="best")
