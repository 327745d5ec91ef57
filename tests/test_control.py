"""The control side (latentpi_lite.core.control_algebra, control_loops, control_stability) against
brute-force loops and hand-derived closed forms."""

import math

import control as ct
import numpy as np
import pytest

from latentpi_lite.core import control_algebra, control_loops, control_stability
from latentpi_lite.core.control_loops import LatentController, LatentPlant

RNG_SEED = 0


def brute_window_integral(latents, goals, window, reset_points):
    """i_t = (1/W) sum over the last min(W, steps since the last reset + 1) latents, current goal."""
    steps, dim = latents.shape
    out = np.zeros((steps, dim))
    start = 0
    for t in range(steps):
        if t in reset_points:
            start = t
        for w in range(window):
            if t - w < start:
                break
            out[t] += (goals[t] - latents[t - w]) / window
    return out


def brute_leaky_integral(latents, goals, leak, reset_points):
    """(1 - lambda) sum_k lambda^k (g_t - z_{t-k}) over the current segment."""
    steps, dim = latents.shape
    out = np.zeros((steps, dim))
    start = 0
    for t in range(steps):
        if t in reset_points:
            start = t
        for k in range(t - start + 1):
            out[t] += (1 - leak) * leak**k * (goals[t] - latents[t - k])
    return out


# ----------------------------------------------------------------------------- linear <=> P

def test_p_linear_round_trip_full_row_rank_batched():
    rng = np.random.default_rng(RNG_SEED)
    weight = rng.normal(size=(4, 3, 16))            # 4 skills, action 3, latent 16: full row rank
    bias = rng.normal(size=(4, 3))
    gain, goal, residual = control_algebra.p_from_linear(weight, bias, return_residual=True)
    np.testing.assert_allclose(gain, -weight)
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    weight_back, bias_back = control_algebra.linear_from_p(gain, goal)
    np.testing.assert_allclose(weight_back, weight)
    np.testing.assert_allclose(bias_back, bias, atol=1e-12)
    latents = rng.normal(size=(4, 16))
    linear_action = np.einsum("cij,cj->ci", weight, latents) + bias
    p_action = np.einsum("cij,cj->ci", gain, goal - latents)
    np.testing.assert_allclose(p_action, linear_action, atol=1e-12)
    # the goal is the minimum-norm one: orthogonal to null(W) (it lies in the row space)
    for skill in range(4):
        null_basis = np.linalg.svd(weight[skill])[2][3:]                # (13, 16)
        np.testing.assert_allclose(null_basis @ goal[skill], 0.0, atol=1e-10)


def test_residual_when_bias_outside_range():
    rng = np.random.default_rng(RNG_SEED + 1)
    weight = rng.normal(size=(3, 2))                 # action 3 > latent 2: range(W) is a plane
    left_null = np.linalg.svd(weight)[0][:, 2]       # unit vector orthogonal to range(W)
    in_range_coeff = np.array([0.7, -1.3])
    outside = 0.4 * left_null
    bias = weight @ in_range_coeff + outside
    gain, goal, residual = control_algebra.p_from_linear(weight, bias, return_residual=True)
    np.testing.assert_allclose(goal, -in_range_coeff, atol=1e-12)   # W has full column rank: unique
    np.testing.assert_allclose(residual, outside, atol=1e-12)
    for latent in rng.normal(size=(5, 2)):
        linear_action = weight @ latent + bias
        np.testing.assert_allclose(linear_action - gain @ (goal - latent), residual, atol=1e-12)
    # the rewrite without the residual is off by exactly |r|
    assert np.linalg.norm(control_algebra.linear_from_p(gain, goal)[1] - bias) == pytest.approx(0.4)


def test_residual_rank_deficient_wide_weight():
    # action 2 < latent 3 but rank 1: b must be parallel to the column a
    column, row = np.array([1.0, 2.0]), np.array([0.5, -1.0, 2.0])
    weight = np.outer(column, row)
    bias = np.array([2.0, -1.0])                     # orthogonal to column
    _, goal, residual = control_algebra.p_from_linear(weight, bias, return_residual=True)
    np.testing.assert_allclose(residual, bias, atol=1e-12)
    np.testing.assert_allclose(goal, 0.0, atol=1e-12)
    bias = 3.0 * column
    _, goal, residual = control_algebra.p_from_linear(weight, bias, return_residual=True)
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    np.testing.assert_allclose(-weight @ goal, bias, atol=1e-12)


@pytest.mark.parametrize("weight, bias", [
    (np.ones(3), np.ones(3)),                 # weight must be 2-D
    (np.ones((3, 2)), np.ones(2)),            # bias length != action_dim
    (np.ones((4, 3, 2)), np.ones((3, 3))),    # batch mismatch
])
def test_p_from_linear_bad_shapes(weight, bias):
    with pytest.raises(ValueError, match="shape"):
        control_algebra.p_from_linear(weight, bias)


def test_linear_from_p_bad_shapes():
    with pytest.raises(ValueError, match="goal shape"):
        control_algebra.linear_from_p(np.ones((3, 2)), np.ones(3))


# ----------------------------------------------------------------------------- integrators

@pytest.mark.parametrize("window", [1, 3, 7, 40])
def test_window_integral_matches_loop(window):
    rng = np.random.default_rng(window)
    latents = rng.normal(size=(2, 25, 3))
    goal = rng.normal(size=(2, 3))
    feature = control_algebra.window_integral(latents, goal, window)
    for batch in range(2):
        goals = np.broadcast_to(goal[batch], (25, 3))
        np.testing.assert_allclose(feature[batch], brute_window_integral(latents[batch], goals, window, {0}),
                                   atol=1e-12)


@pytest.mark.parametrize("leak", [0.0, 0.5, 0.9])
def test_leaky_integral_matches_recursion(leak):
    rng = np.random.default_rng(7)
    latents = rng.normal(size=(3, 30, 2))
    goal = rng.normal(size=(3, 2))
    feature = control_algebra.leaky_integral(latents, goal, leak)
    expected = np.zeros_like(latents)
    state = np.zeros((3, 2))
    for t in range(30):
        state = leak * state + (1 - leak) * (goal - latents[:, t])
        expected[:, t] = state
    np.testing.assert_allclose(feature, expected, atol=1e-12)


LABELS = np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 2, 2, 2, 2, 2, 2, 2, 1, 1])


@pytest.mark.parametrize("reset", [True, False])
@pytest.mark.parametrize("window", [1, 3, 5, 25])
def test_switching_window_integral_matches_loop(reset, window):
    rng = np.random.default_rng(11)
    goal_table = rng.normal(size=(3, 2))
    latents = rng.normal(size=(2, LABELS.size, 2))
    labels = np.stack([LABELS, LABELS[::-1]])
    feature = control_algebra.switching_window_integral(latents, labels, goal_table, window, reset=reset)
    for batch in range(2):
        switches = set(np.flatnonzero(np.diff(labels[batch])) + 1) if reset else set()
        expected = brute_window_integral(latents[batch], goal_table[labels[batch]], window, {0} | switches)
        np.testing.assert_allclose(feature[batch], expected, atol=1e-12)


@pytest.mark.parametrize("reset", [True, False])
@pytest.mark.parametrize("leak", [0.0, 0.3, 0.95])
def test_switching_leaky_integral_matches_loop(reset, leak):
    rng = np.random.default_rng(12)
    goal_table = rng.normal(size=(3, 2))
    latents = rng.normal(size=(LABELS.size, 2))
    feature = control_algebra.switching_leaky_integral(latents, LABELS, goal_table, leak, reset=reset)
    switches = set(np.flatnonzero(np.diff(LABELS)) + 1) if reset else set()
    expected = brute_leaky_integral(latents, goal_table[LABELS], leak, {0} | switches)
    np.testing.assert_allclose(feature, expected, atol=1e-12)


def test_switching_integrals_reduce_to_constant_goal_versions():
    rng = np.random.default_rng(13)
    latents = rng.normal(size=(4, 15, 3))
    goal_table = rng.normal(size=(2, 3))
    labels = np.ones((4, 15), dtype=int)
    for reset in (True, False):
        np.testing.assert_allclose(
            control_algebra.switching_window_integral(latents, labels, goal_table, 4, reset=reset),
            control_algebra.window_integral(latents, np.broadcast_to(goal_table[1], (4, 3)), 4), atol=1e-12)
        np.testing.assert_allclose(
            control_algebra.switching_leaky_integral(latents, labels, goal_table, 0.8, reset=reset),
            control_algebra.leaky_integral(latents, np.broadcast_to(goal_table[1], (4, 3)), 0.8), atol=1e-12)


@pytest.mark.parametrize("call, match", [
    (lambda: control_algebra.window_integral(np.zeros((5, 2)), np.zeros(2), 0), "window"),
    (lambda: control_algebra.window_integral(np.zeros((5, 2)), np.zeros(2), 2.0), "window"),
    (lambda: control_algebra.window_integral(np.zeros((5, 2)), np.zeros(2), True), "window"),
    (lambda: control_algebra.window_integral(np.zeros(5), np.zeros(1), 2), "shape"),
    (lambda: control_algebra.window_integral(np.zeros((5, 2)), np.zeros(3), 2), "goal"),
    (lambda: control_algebra.leaky_integral(np.zeros((5, 2)), np.zeros(2), 1.0), "leak"),
    (lambda: control_algebra.leaky_integral(np.zeros((5, 2)), np.zeros(2), -0.1), "leak"),
    (lambda: control_algebra.leaky_integral(np.zeros((5, 2)), np.zeros(3), 0.5), "goal"),
    (lambda: control_algebra.switching_window_integral(np.zeros((5, 2)), np.zeros(4, int), np.zeros((2, 2)), 2),
     "skill_labels shape"),
    (lambda: control_algebra.switching_window_integral(np.zeros((5, 2)), np.zeros(5), np.zeros((2, 2)), 2),
     "integers"),
    (lambda: control_algebra.switching_window_integral(np.zeros((5, 2)), np.full(5, 2), np.zeros((2, 2)), 2),
     r"\[0, 2\)"),
    (lambda: control_algebra.switching_leaky_integral(np.zeros((5, 2)), np.zeros(5, int), np.zeros((2, 3)), 0.5),
     "goal_table"),
])
def test_integrator_bad_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# ----------------------------------------------------------------------------- transfer functions

@pytest.mark.parametrize("window", [1, 2, 5, 12])
def test_window_fir_dc_gain_and_eq6_scaling(window):
    fir = control_loops.window_integrator_tf(window)
    assert fir.dt == 1
    assert ct.dcgain(fir) == pytest.approx(1.0)
    assert np.all(np.abs(ct.poles(fir)) < 1e-12)                     # FIR: every pole at 0
    kp, ki = 0.3, 0.07
    controller = LatentController(kp, ki, "window", window=window)
    assert controller.dc_gain() == pytest.approx(kp + window * ki)
    assert ct.dcgain(controller.transfer_function()) == pytest.approx(kp + window * ki)
    # W K_I * (average) = K_I * (sum of the last W errors)
    rng = np.random.default_rng(window)
    latents, goal = rng.normal(size=(30, 1)), np.array([0.4])
    errors = goal - latents[:, 0]
    window_sum = np.array([errors[max(0, t - window + 1): t + 1].sum() for t in range(30)])
    np.testing.assert_allclose(window * control_algebra.window_integral(latents, goal, window)[:, 0], window_sum,
                               atol=1e-12)
    # the zero-state FIR on the error sequence is the package's integrator (same start convention)
    filtered = ct.forced_response(fir, np.arange(30.0), errors).outputs
    np.testing.assert_allclose(filtered, control_algebra.window_integral(latents, goal, window)[:, 0], atol=1e-12)


@pytest.mark.parametrize("window", [2, 5, 9])
def test_window_fir_frequency_response_is_dirichlet_kernel(window):
    omega = np.linspace(0.05, np.pi, 40)
    response = ct.frequency_response(control_loops.window_integrator_tf(window), omega).complex.reshape(-1)
    expected = np.abs(np.sin(window * omega / 2) / (window * np.sin(omega / 2)))
    np.testing.assert_allclose(np.abs(response), expected, atol=1e-12)
    # a notch at each frequency that fits whole periods into the window
    notch = ct.frequency_response(control_loops.window_integrator_tf(window), [2 * np.pi / window])
    assert abs(notch.complex.reshape(-1)[0]) < 1e-12


def test_leaky_and_true_integrator_tfs():
    leak = 0.8
    omega = np.linspace(0.05, np.pi, 30)
    response = ct.frequency_response(control_loops.leaky_integrator_tf(leak), omega).complex.reshape(-1)
    np.testing.assert_allclose(response, (1 - leak) / (1 - leak * np.exp(-1j * omega)), atol=1e-12)
    assert ct.dcgain(control_loops.leaky_integrator_tf(leak)) == pytest.approx(1.0)
    leaky_pi = LatentController(0.5, 0.1, "leaky", leak=leak)
    assert leaky_pi.dc_gain() == pytest.approx(0.5 + 0.1 / (1 - leak))
    assert ct.dcgain(leaky_pi.transfer_function()) == pytest.approx(leaky_pi.dc_gain())
    rng = np.random.default_rng(3)
    errors = rng.normal(size=20)
    running_sum = ct.forced_response(control_loops.true_integrator_tf(), np.arange(20.0), errors).outputs
    np.testing.assert_allclose(running_sum, np.cumsum(errors), atol=1e-12)
    assert LatentController(0.5, 0.1, "true").dc_gain() == math.inf


@pytest.mark.parametrize("controller", [
    LatentController(0.5), LatentController(0.5, 0.1, "window", window=4),
    LatentController(0.5, 0.1, "leaky", leak=0.7), LatentController(0.5, 0.1, "true"),
])
def test_controller_polynomials_match_transfer_function(controller):
    numerator, denominator = controller.polynomials()
    for q in (0.3 + 0.4j, 1.7, -2.0 + 1j):
        expected = complex(controller.transfer_function()(q))
        assert np.polyval(numerator, q) / np.polyval(denominator, q) == pytest.approx(expected)


# ----------------------------------------------------------------------------- closed loops

def test_closed_loop_poles_window2_integrator_plant_hand_derived():
    # C = kp + ki (1 + 1/q) = ((kp + ki) q + ki) / q, P = b / (q - 1)
    # char: q (q - 1) + b ((kp + ki) q + ki) = q^2 + (b (kp + ki) - 1) q + b ki
    kp, ki, b = 0.4, 0.15, 1.3
    plant, controller = LatentPlant("integrator", gain=b), LatentController(kp, ki, "window", window=2)
    expected = np.sort_complex(np.roots([1.0, b * (kp + ki) - 1.0, b * ki]))
    np.testing.assert_allclose(np.sort_complex(control_loops.closed_loop_poles(plant, controller)), expected, atol=1e-10)
    np.testing.assert_allclose(control_loops.characteristic_polynomial(plant, controller),
                               [1.0, b * (kp + ki) - 1.0, b * ki], atol=1e-14)


def test_closed_loop_poles_true_pi_lag_plant_hand_derived():
    # C = ((kp + ki) q - kp) / (q - 1), P = c / (q - a) with c = (1 - a) gain
    # char: (q - 1)(q - a) + c ((kp + ki) q - kp)
    kp, ki, gain, a = 0.6, 0.2, 2.0, 0.7
    c = (1 - a) * gain
    plant, controller = LatentPlant("lag", gain=gain, pole=a), LatentController(kp, ki, "true")
    char = [1.0, -(1 + a) + c * (kp + ki), a - c * kp]
    np.testing.assert_allclose(np.sort_complex(control_loops.closed_loop_poles(plant, controller)),
                               np.sort_complex(np.roots(char)), atol=1e-10)


def test_window1_stability_boundary_closed_form():
    # W = 1: C = kp + ki, single pole 1 - b (kp + ki): stable iff 0 < b (kp + ki) < 2
    kp, b = 0.5, 1.0
    ki_values = np.linspace(0.0, 2.0, 81)
    radius = control_loops.spectral_radius_sweep(LatentPlant("integrator", gain=b), kp, ki_values, [1])[0]
    np.testing.assert_allclose(radius, np.abs(1 - b * (kp + ki_values)), atol=1e-12)
    assert np.array_equal(radius < 1, b * (kp + ki_values) < 2)


def test_sweep_matches_python_control_poles():
    plant = LatentPlant("lag", pole=0.8)
    ki_values = [0.0, 0.05, 0.3]
    radius = control_loops.spectral_radius_sweep(plant, 0.5, ki_values, [3, None])
    for column, ki in enumerate(ki_values):
        assert radius[0, column] == pytest.approx(
            control_loops.spectral_radius(plant, LatentController(0.5, ki, "window", window=3)))
        assert radius[1, column] == pytest.approx(control_loops.spectral_radius(plant, LatentController(0.5, ki, "true")))


def brute_loop(plant, controller, goal, disturbance):
    """z_{t+1} = a z_t + b (u_t + d_t), u_t from the package's integrators on the history so far."""
    a, b = plant.difference_equation()
    steps = goal.size
    latent, action = np.zeros(steps), np.zeros(steps)
    for t in range(steps):
        errors = goal[t] - latent[: t + 1]
        if controller.integrator == "window":
            integral = errors[-controller.window:].sum()
        elif controller.integrator == "leaky":
            integral = sum(controller.leak**k * errors[t - k] for k in range(t + 1))
        elif controller.integrator == "true":
            integral = errors.sum()
        else:
            integral = 0.0
        action[t] = controller.kp * errors[-1] + controller.ki * integral
        if t + 1 < steps:
            latent[t + 1] = a * latent[t] + b * (action[t] + disturbance[t])
    return latent, action


@pytest.mark.parametrize("plant", [LatentPlant("integrator", gain=0.8), LatentPlant("lag", gain=1.5, pole=0.6)])
@pytest.mark.parametrize("controller", [
    LatentController(0.5), LatentController(0.5, 0.05, "window", window=6),
    LatentController(0.4, 0.05, "leaky", leak=0.85), LatentController(0.4, 0.03, "true"),
])
def test_simulate_loop_matches_difference_equation(plant, controller):
    steps = 60
    goal = np.ones(steps)                                  # constant goal: integrators agree on conventions
    disturbance = np.where(np.arange(steps) >= 30, 0.3, 0.0)
    response = control_loops.simulate_loop(plant, controller, steps, goal=goal, disturbance=disturbance)
    latent, action = brute_loop(plant, controller, goal, disturbance)
    np.testing.assert_allclose(response.latent, latent, atol=1e-10)
    np.testing.assert_allclose(response.action, action, atol=1e-10)


@pytest.mark.parametrize("plant", [LatentPlant("integrator"), LatentPlant("lag", pole=0.8)])
@pytest.mark.parametrize("controller", [
    LatentController(0.5), LatentController(0.5, 0.05, "window", window=5),
    LatentController(0.5, 0.05, "leaky", leak=0.9), LatentController(0.5, 0.05, "true"),
])
def test_steady_state_offset_matches_simulation(plant, controller):
    disturbance = 0.7
    simulated = control_loops.simulate_loop(plant, controller, 800, goal=0.0, disturbance=disturbance).latent[-1]
    assert simulated == pytest.approx(control_loops.steady_state_offset(plant, controller, disturbance), abs=1e-8)


def test_offset_reduction_factor_closed_forms():
    kp, ki = 0.5, 0.05
    integrator, lag = LatentPlant("integrator"), LatentPlant("lag", gain=2.0, pole=0.8)
    for window in (1, 4, 10):
        controller = LatentController(kp, ki, "window", window=window)
        assert control_loops.offset_reduction_factor(integrator, controller) == pytest.approx(kp / (kp + window * ki))
        assert control_loops.offset_reduction_factor(lag, controller) == pytest.approx(
            (1 + kp * 2.0) / (1 + (kp + window * ki) * 2.0))
        assert 0 < control_loops.offset_reduction_factor(integrator, controller) < 1
    # leaky with lambda = 1 - 1/W has the DC gain of the window W: the same offset
    assert control_loops.steady_state_offset(integrator, LatentController(kp, ki, "leaky", leak=0.9)) == pytest.approx(
        control_loops.steady_state_offset(integrator, LatentController(kp, ki, "window", window=10)))
    assert control_loops.offset_reduction_factor(integrator, LatentController(kp, ki, "true")) == 0.0


def test_ramp_tracking_error_matches_simulation():
    rate, steps = 0.01, 800
    ramp = rate * np.arange(steps)
    integrator = LatentPlant("integrator", gain=1.2)
    for controller in (LatentController(0.5), LatentController(0.5, 0.05, "window", window=8),
                       LatentController(0.5, 0.05, "true")):
        response = control_loops.simulate_loop(integrator, controller, steps, goal=ramp)
        error = response.goal[-1] - response.latent[-1]
        assert error == pytest.approx(control_loops.ramp_tracking_error(integrator, controller, rate), abs=1e-8)
    assert control_loops.ramp_tracking_error(integrator, LatentController(0.5), rate) == pytest.approx(rate / (1.2 * 0.5))
    lag = LatentPlant("lag", gain=1.0, pole=0.8)
    window_pi = LatentController(0.5, 0.05, "window", window=8)
    assert control_loops.ramp_tracking_error(lag, window_pi, rate) == math.inf
    errors = ramp - control_loops.simulate_loop(lag, window_pi, steps, goal=ramp).latent
    assert errors[-1] > errors[steps // 2] > 0                       # grows without bound
    true_pi = LatentController(0.5, 0.05, "true")
    errors = ramp - control_loops.simulate_loop(lag, true_pi, steps, goal=ramp).latent
    assert errors[-1] == pytest.approx(rate / (0.05 * 1.0), abs=1e-6)


def test_unstable_loop_has_no_steady_state():
    unstable = LatentController(2.5)                                   # pole 1 - 2.5 = -1.5
    assert control_loops.spectral_radius(LatentPlant("integrator"), unstable) == pytest.approx(1.5)
    with pytest.raises(ValueError, match="unstable"):
        control_loops.steady_state_offset(LatentPlant("integrator"), unstable)
    with pytest.raises(ValueError, match="unstable"):
        control_loops.ramp_tracking_error(LatentPlant("integrator"), unstable, 0.1)


def test_switching_loop_single_skill_matches_python_control():
    plant = LatentPlant("integrator", gain=0.9)
    for controller in (LatentController(0.5, 0.05, "window", window=7),
                       LatentController(0.5, 0.05, "leaky", leak=0.8), LatentController(0.5, 0.02, "true")):
        goal_table = np.array([[1.0, -2.0]])
        response = control_loops.simulate_switching_loop(plant, controller, goal_table, np.zeros(50, int),
                                                         disturbance=[0.2, -0.1])
        for channel in range(2):
            expected = control_loops.simulate_loop(plant, controller, 50, goal=goal_table[0, channel],
                                                   disturbance=[0.2, -0.1][channel])
            np.testing.assert_allclose(response.latent[:, channel], expected.latent, atol=1e-10)
            np.testing.assert_allclose(response.action[:, channel], expected.action, atol=1e-10)


def test_switching_loop_reset_restarts_the_window():
    plant, window = LatentPlant("integrator"), 10
    controller = LatentController(0.5, 0.05, "window", window=window)
    goal_table = np.array([[1.0], [-0.5]])
    labels = np.repeat([0, 1], [60, 40])
    with_reset = control_loops.simulate_switching_loop(plant, controller, goal_table, labels, reset=True)
    without = control_loops.simulate_switching_loop(plant, controller, goal_table, labels, reset=False)
    np.testing.assert_allclose(with_reset.latent[:61], without.latent[:61])   # identical before the switch
    # with reset the first step of skill 1 integrates one error; without, W errors to the new goal
    assert with_reset.integral[60, 0] == pytest.approx(-0.5 - with_reset.latent[60, 0])
    assert without.integral[60, 0] == pytest.approx(window * -0.5 - without.latent[51:61, 0].sum())
    assert without.integral[60, 0] == pytest.approx(window * (-0.5 - 1.0), abs=1e-2)   # z settled near 1
    for response in (with_reset, without):
        assert response.latent[-1, 0] == pytest.approx(-0.5, abs=1e-2)
    # the no-reset kick overshoots the new goal (-0.5, approached from above) much further
    overshoot_reset = -0.5 - with_reset.latent[60:, 0].min()
    overshoot_without = -0.5 - without.latent[60:, 0].min()
    assert 0 < overshoot_reset < 0.3 < 0.6 < overshoot_without


# ----------------------------------------------------------------------------- stability limits, step metrics

def test_jury_test_agrees_with_the_roots():
    rng = np.random.default_rng(RNG_SEED)
    for degree in range(1, 13):
        for _ in range(100):
            coefficients = rng.normal(size=degree + 1) * rng.uniform(0.1, 3.0)
            radius = np.max(np.abs(np.roots(coefficients)))
            if abs(radius - 1) > 1e-8:
                assert control_stability.jury_stable(coefficients) == (radius < 1), coefficients
        inside = rng.uniform(0, 0.99, degree) * np.exp(1j * rng.uniform(0, np.pi, degree))
        stable = np.real(np.poly(np.concatenate([inside, inside.conj()])))
        assert control_stability.jury_stable(stable)
        assert control_stability.jury_stable(np.concatenate([[0.0, 0.0], stable]))           # leading zeros ignored
        assert not control_stability.jury_stable(np.polymul(stable, [1.0, -1.01]))


def test_jury_test_second_order_textbook_conditions():
    assert not control_stability.jury_stable(np.poly([1.0, 0.5]))           # a root on the circle is not inside
    # q^2 + a1 q + a0 is stable iff |a0| < 1, 1 + a1 + a0 > 0, 1 - a1 + a0 > 0
    for a1 in np.linspace(-2.5, 2.5, 41):
        for a0 in np.linspace(-1.4, 1.4, 37):
            conditions = abs(a0) < 1 and 1 + a1 + a0 > 0 and 1 - a1 + a0 > 0
            if min(abs(abs(a0) - 1), abs(1 + a1 + a0), abs(1 - a1 + a0)) > 1e-9:
                assert control_stability.jury_stable([1.0, a1, a0]) == conditions


@pytest.mark.parametrize("kp, b", [(0.5, 1.0), (0.3, 2.0)])
def test_ki_stability_limits_hand_derived(kp, b):
    plant = LatentPlant("integrator", gain=b)
    limit = lambda **kwargs: control_stability.ki_stability_limit(plant, LatentController(kp, 0.1, **kwargs))  # noqa: E731
    assert limit(integrator="window", window=1) == pytest.approx(2 / b - kp, rel=1e-8)      # b (kp + ki) < 2
    assert limit(integrator="window", window=2) == pytest.approx(1 / b, rel=1e-8)           # b ki < 1
    assert limit(integrator="true") == pytest.approx(4 / b - 2 * kp, rel=1e-8)               # Jury: 1 - a1 + a0 > 0
    leak = 0.9
    assert limit(integrator="leaky", leak=leak) == pytest.approx((1 + leak) * (2 - b * kp) / b, rel=1e-8)
    # the longer the window, the less integral gain the loop tolerates; the true integral tolerates the most
    windows = [limit(integrator="window", window=window) for window in (1, 2, 3, 5, 10, 20)]
    assert all(shorter > longer for shorter, longer in zip(windows, windows[1:]))
    assert limit(integrator="true") > windows[0]


def test_ki_stability_limit_is_the_spectral_radius_crossing():
    plant = LatentPlant("lag", pole=0.8)
    controller = LatentController(0.5, 0.05, "window", window=10)
    limit = control_stability.ki_stability_limit(plant, controller)
    below, above = (LatentController(0.5, limit * factor, "window", window=10) for factor in (0.999, 1.001))
    assert control_loops.spectral_radius(plant, below) < 1 < control_loops.spectral_radius(plant, above)
    assert control_stability.ki_stability_limit(plant, LatentController(0.5, 0.05, "true")) == pytest.approx(17.0)
    assert control_stability.ki_stability_limit(plant, LatentController(0.5, 0.05, "true"), ki_max=10.0) == math.inf
    assert control_stability.ki_stability_limit(LatentPlant(gain=5.0), controller) == 0.0   # the P loop is unstable already


def test_step_metrics_closed_forms():
    # P on the integrator plant: z_t = 1 - (1 - b kp)^t, no overshoot, inside 2 % once (1 - b kp)^t <= 0.02
    plant = LatentPlant("integrator")
    metrics = control_stability.step_metrics(plant, LatentController(0.5), 60)
    assert metrics.final == 1.0 and metrics.overshoot == 0.0 and metrics.settling_step == 6   # 0.5^6 < 0.02 < 0.5^5
    response = control_loops.simulate_loop(plant, LatentController(0.5, 0.05, "window", window=10), 60, goal=1.0)
    metrics = control_stability.step_metrics(plant, LatentController(0.5, 0.05, "window", window=10), 60)
    assert metrics.peak == pytest.approx(response.latent.max()) and metrics.overshoot == pytest.approx(metrics.peak - 1)
    assert np.all(np.abs(response.latent[metrics.settling_step:] - 1) <= 0.02)
    assert abs(response.latent[metrics.settling_step - 1] - 1) > 0.02
    lag = LatentPlant("lag", pole=0.8)
    assert control_stability.step_metrics(lag, LatentController(0.5), 60).final == pytest.approx(1 / 3)   # kp k / (1 + kp k)
    assert control_stability.step_metrics(lag, LatentController(0.5, 0.05, "true"), 60).settling_step is None   # still creeping


@pytest.mark.parametrize("make", [
    lambda: LatentController(0.5, 0.1),                              # ki without an integrator
    lambda: LatentController(0.5, 0.1, "window"),                    # window missing
    lambda: LatentController(0.5, 0.1, "window", window=0),
    lambda: LatentController(0.5, 0.1, "leaky", leak=1.0),
    lambda: LatentController(0.5, 0.1, "leaky", leak=0.5, window=3),
    lambda: LatentController(0.5, 0.1, "pid"),
    lambda: LatentController(float("nan")),
    lambda: LatentPlant("double-integrator"),
    lambda: LatentPlant("lag", pole=1.0),
    lambda: LatentPlant("integrator", gain=0.0),
    lambda: control_loops.simulate_loop(LatentPlant(), LatentController(0.5), 10, goal=np.ones(9)),
    lambda: control_loops.simulate_loop(LatentPlant(), LatentController(0.5), 1),
    lambda: control_loops.closed_loop(LatentController(0.5), LatentPlant()),
    lambda: control_loops.simulate_switching_loop(LatentPlant(), LatentController(0.5), np.zeros((2, 2)),
                                                  np.zeros(5, int), disturbance=np.zeros(3)),
    lambda: control_loops.spectral_radius_sweep(LatentPlant(), 0.5, [], [1]),
    lambda: control_stability.jury_stable([0.0, 0.0]),
    lambda: control_stability.jury_stable([1.0, float("nan")]),
    lambda: control_stability.ki_stability_limit(LatentPlant(), LatentController(0.5)),
    lambda: control_stability.ki_stability_limit(LatentPlant(), LatentController(0.5, 0.1, "true"), ki_max=0.0),
    lambda: control_stability.step_metrics(LatentPlant(), LatentController(0.5), 60, band=0.0),
    lambda: control_stability.step_metrics(LatentPlant(), LatentController(2.5), 60),      # unstable: no final value
])
def test_model_builder_bad_inputs(make):
    with pytest.raises(ValueError):
        make()


def test_notebook01_figures_writes_every_figure_with_provenance(tmp_path):
    from latentpi_lite.context import RunContext
    from latentpi_lite.experiments.teaching import notebook01 as experiments
    from latentpi_lite.provenance import provenance_path

    paths = experiments.notebook01_figures(RunContext("quick", tmp_path, tmp_path / "r", command="pytest")).files
    assert sorted(path.name for path in paths) == sorted([
        "01_linear_vs_p.png", "01_integrator_bode.png", "01_step_responses.png", "01_stability.png",
        "01_steady_state.png", "01_skill_switch.png"])
    for path in paths:
        assert path.stat().st_size > 1000
        assert provenance_path(path).exists()
