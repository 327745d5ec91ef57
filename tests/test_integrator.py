"""latentpi_lite.core.integrator: the sequence form, the step form and a brute-force loop agree."""

import numpy as np
import pytest
import torch

from latentpi_lite.core import control_algebra, integrator
from latentpi_lite.core.integrator import RollingWindow, integral_feature, switch_starts, window_sums


def brute_sums(values, window, starts):
    """``values (B, T, d)``, ``starts (B, T)`` bool -> sums ``(B, T, d)``, counts ``(B, T)`` by loops."""
    batch, steps, _ = values.shape
    sums, counts = np.zeros_like(values), np.zeros((batch, steps))
    for b in range(batch):
        last_start = 0
        for t in range(steps):
            if starts[b, t]:
                last_start = t
            for s in range(max(t - window + 1, last_start), t + 1):
                sums[b, t] += values[b, s]
                counts[b, t] += 1
    return sums, counts


def random_case(seed, batch=3, steps=17, dim=4, n_skills=3):
    rng = np.random.default_rng(seed)
    values = rng.normal(size=(batch, steps, dim))
    skills = np.repeat(rng.integers(0, n_skills, size=(batch, steps)), 2, axis=1)[:, :steps]
    return values, skills


@pytest.mark.parametrize("window", [1, 2, 5, 30])
@pytest.mark.parametrize("reset", [True, False])
def test_sequence_form_step_form_and_loop_agree(window, reset):
    values, skills = random_case(window)
    starts = switch_starts(skills) if reset else np.zeros(skills.shape, bool)
    expected_sums, expected_counts = brute_sums(values, window, starts)

    sums, counts = window_sums(torch.tensor(values), window, starts=torch.tensor(starts))
    np.testing.assert_allclose(sums.numpy(), expected_sums, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(counts.numpy(), expected_counts)

    rolling = RollingWindow(values.shape[0], window, values.shape[2], dtype=torch.float64)
    for t in range(values.shape[1]):
        rolling.restart(torch.tensor(starts[:, t]))
        step_sums, step_counts = rolling.push(torch.tensor(values[:, t]))
        np.testing.assert_allclose(step_sums.numpy(), expected_sums[:, t], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(step_counts.numpy(), expected_counts[:, t])


def test_numpy_in_numpy_out_equal_to_the_tensor_path():
    values, skills = random_case(0)
    starts = switch_starts(skills)
    valid = np.arange(values.shape[1])[None] < np.array([[17], [9], [4]])
    sums, counts = window_sums(values, 4, valid, starts)
    assert isinstance(sums, np.ndarray) and sums.dtype == np.float64 and counts.shape == skills.shape
    tensor_sums, tensor_counts = window_sums(torch.tensor(values), 4, torch.tensor(valid),
                                             torch.tensor(starts))
    assert np.array_equal(sums, tensor_sums.numpy()) and np.array_equal(counts, tensor_counts.numpy())


def test_integral_feature_is_the_papers_average_of_errors():
    values, _ = random_case(1)
    goals = np.random.default_rng(2).normal(size=(5, values.shape[-1]))
    window = 3
    sums, counts = window_sums(values, window)
    feature = integral_feature(goals, sums, counts, window)                    # (B, T, C, d)
    for b, t, c in [(0, 0, 0), (1, 1, 4), (2, 10, 2)]:
        errors = [goals[c] - values[b, s] for s in range(max(0, t - window + 1), t + 1)]
        np.testing.assert_allclose(feature[b, t, c], np.sum(errors, axis=0) / window, atol=1e-12)


def test_control_integrals_are_the_integrator_divided_by_the_window():
    values, skills = random_case(3)
    table = np.random.default_rng(4).normal(size=(3, values.shape[-1]))
    sums, counts = window_sums(values, 5, starts=switch_starts(skills))
    expected = (counts[..., None] * table[skills] - sums) / 5
    assert np.array_equal(control_algebra.switching_window_integral(values, skills, table, 5, reset=True), expected)


def test_switch_starts_marks_label_changes_only():
    skills = torch.tensor([[0, 0, 1, 1, 0], [2, 2, 2, 2, 2]])
    assert switch_starts(skills).tolist() == [[False, False, True, False, True], [False] * 5]
    assert switch_starts(skills.numpy()).tolist() == switch_starts(skills).tolist()


@pytest.mark.parametrize("window", [0, -1, 2.0, True, "3"])
def test_bad_window_is_named(window):
    with pytest.raises(ValueError, match="window must be an int"):
        integrator.check_window(window)
    with pytest.raises(ValueError, match="window must be an int"):
        window_sums(torch.zeros(1, 3, 2), window)
