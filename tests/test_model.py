"""The skill model against brute-force loops and closed forms (latentpi_lite.core.model)."""

import math

import numpy as np
import pytest
import torch

from latentpi_lite.core import control_algebra
from latentpi_lite.core.inputs import check_sequences
from latentpi_lite.core.integrator import integral_feature, window_sums
from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.policy import SkillPolicy

SMALL = dict(encoder_hidden=(16,), decoder_hidden=(16,), lstm_hidden=8)


def make_model(head="pi", obs_dim=5, act_dim=2, latent_dim=3, n_skills=4, window=3, seed=0, **kw):
    torch.manual_seed(seed)
    cfg = ModelConfig(obs_dim=obs_dim, act_dim=act_dim, head=head, latent_dim=latent_dim,
                      n_skills=n_skills, integral_window=window, **{**SMALL, **kw})
    model = SwitchingSkillModel(cfg)
    # Non-trivial normalisation so the Jacobian term and inverse are exercised.
    model.normalizer.mean.copy_(torch.linspace(-1, 1, obs_dim))
    model.normalizer.std.copy_(torch.linspace(0.5, 2, obs_dim))
    return model


def random_batch(batch=3, steps=7, obs_dim=5, act_dim=2, seed=1, pad=True):
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(batch, steps, obs_dim, generator=gen)
    actions = torch.randn(batch, steps, act_dim, generator=gen)
    mask = torch.ones(batch, steps, dtype=torch.bool)
    if pad:
        mask[0, steps - 2:] = False
        mask[-1, 3:] = False
    return obs, actions, mask


# ------------------------------------------------------------------ the integrator

def brute_window_sums(values, window, valid, starts):
    """Loop over every step and every earlier step."""
    batch, steps, dim = values.shape
    sums = np.zeros((batch, steps, dim))
    counts = np.zeros((batch, steps))
    for b in range(batch):
        for t in range(steps):
            last_start = max([s for s in range(t + 1) if starts[b, s]], default=0)
            for s in range(max(t - window + 1, last_start), t + 1):
                if valid[b, s]:
                    sums[b, t] += values[b, s]
                    counts[b, t] += 1
    return sums, counts


@pytest.mark.parametrize("window", [1, 2, 4, 20])
def test_window_sums_match_brute_force_with_masks_and_starts(window):
    rng = np.random.default_rng(window)
    values = rng.normal(size=(4, 11, 3))
    valid = rng.uniform(size=(4, 11)) > 0.2
    starts = rng.uniform(size=(4, 11)) > 0.7
    sums, counts = window_sums(torch.tensor(values, dtype=torch.float32), window,
                               torch.tensor(valid), torch.tensor(starts))
    expected_sums, expected_counts = brute_window_sums(values, window, valid, starts)
    np.testing.assert_allclose(sums.numpy(), expected_sums, atol=1e-5)
    np.testing.assert_allclose(counts.numpy(), expected_counts, atol=0)


def test_window_sums_broadcast_over_latent_samples():
    rng = np.random.default_rng(0)
    values = torch.tensor(rng.normal(size=(2, 3, 9, 4)), dtype=torch.float32)   # (S, B, T, d)
    valid = torch.tensor(rng.uniform(size=(3, 9)) > 0.3)
    sums, counts = window_sums(values, 3, valid)
    for sample in range(2):
        expected, expected_counts = brute_window_sums(values[sample].numpy(), 3, valid.numpy(),
                                                      np.zeros((3, 9), bool))
        np.testing.assert_allclose(sums[sample].numpy(), expected, atol=1e-5)
        np.testing.assert_allclose(counts[sample].numpy(), expected_counts)


@pytest.mark.parametrize("window", [1, 3, 8])
def test_integral_feature_equals_control_window_integral(window):
    rng = np.random.default_rng(window)
    latents = rng.normal(size=(2, 10, 3))
    goals = rng.normal(size=(4, 3))
    sums, counts = window_sums(torch.tensor(latents, dtype=torch.float32), window)
    feature = integral_feature(torch.tensor(goals, dtype=torch.float32), sums, counts, window)
    assert feature.shape == (2, 10, 4, 3)
    for skill in range(4):
        expected = control_algebra.window_integral(latents, goals[skill], window)
        np.testing.assert_allclose(feature[:, :, skill].numpy(), expected, atol=1e-5)


def test_window_reset_at_switches_equals_control_switching_integral():
    rng = np.random.default_rng(3)
    latents = rng.normal(size=(2, 12, 3))
    labels = np.array([[0, 0, 0, 1, 1, 1, 1, 1, 2, 2, 0, 0], [1] * 5 + [3] * 7])
    goals = rng.normal(size=(4, 3))
    starts = np.zeros(labels.shape, bool)
    starts[:, 1:] = labels[:, 1:] != labels[:, :-1]
    sums, counts = window_sums(torch.tensor(latents, dtype=torch.float32), 4,
                               starts=torch.tensor(starts))
    feature = integral_feature(torch.tensor(goals, dtype=torch.float32), sums, counts, 4).numpy()
    active = np.take_along_axis(feature, labels[..., None, None].repeat(3, -1), axis=-2)[..., 0, :]
    expected = control_algebra.switching_window_integral(latents, labels, goals, 4, reset=True)
    np.testing.assert_allclose(active, expected, atol=1e-5)


# ------------------------------------------------------------------ heads

def test_pi_means_match_eq6_brute_force():
    model = make_model("pi", window=3)
    latent = torch.randn(2, 6, 3)
    with torch.no_grad():
        means, _ = model.action_distribution(latent)
    goals = model.skills.goals.detach().numpy()
    gain_p = model.skills.gain_p.detach().numpy()
    gain_i = model.skills.gain_i.detach().numpy()
    z = latent.numpy()
    for skill in range(4):
        integral = control_algebra.window_integral(z, goals[skill], 3)              # i_t, (B, T, d)
        for b in range(2):
            for t in range(6):
                expected = (gain_p[skill] @ (goals[skill] - z[b, t])
                            + 3 * gain_i[skill] @ integral[b, t])           # K_P e + W K_I i
                np.testing.assert_allclose(means[b, t, skill].numpy(), expected, atol=1e-5)


def test_p_head_equals_linear_head_under_k_minus_w():
    model = make_model("p", act_dim=2, latent_dim=3, n_skills=4)
    rng = np.random.default_rng(0)
    weight = rng.normal(size=(4, 2, 3))                                     # W per skill
    bias = rng.normal(size=(4, 2))
    gain, goal = control_algebra.p_from_linear(weight, bias)                       # K = -W, g = -W^+ b
    np.testing.assert_allclose(gain, -weight)
    np.testing.assert_allclose(goal, -np.einsum("cij,cj->ci", np.linalg.pinv(weight), bias))
    with torch.no_grad():
        model.skills.gain_p.copy_(torch.tensor(gain))
        model.skills.goals.copy_(torch.tensor(goal))
    latent = torch.randn(3, 5, 3)
    with torch.no_grad():
        means, _ = model.action_distribution(latent)
    expected = np.einsum("cmd,btd->btcm", weight, latent.numpy()) + bias
    np.testing.assert_allclose(means.numpy(), expected, atol=1e-5)
    # The same (W, b) in an MDN head gives the same means: the predecessor's equivalence.
    mdn = make_model("mdn", act_dim=2, latent_dim=3, n_skills=4)
    with torch.no_grad():
        mdn.skills.weight.copy_(torch.tensor(weight))
        mdn.skills.bias.copy_(torch.tensor(bias))
        np.testing.assert_allclose(mdn.action_distribution(latent)[0].numpy(), expected, atol=1e-5)
    back_weight, back_bias = control_algebra.linear_from_p(gain, goal)
    np.testing.assert_allclose(back_weight, weight)
    np.testing.assert_allclose(back_bias, bias, atol=1e-10)


def test_p_head_has_no_integral_and_pi_head_depends_on_history():
    p_model, pi_model = make_model("p"), make_model("pi")
    assert p_model.skills.gain_i is None
    latent = torch.randn(1, 5, 3)
    changed = latent.clone()
    changed[0, 1] += 1.0                                                    # a past latent only
    with torch.no_grad():
        for model, should_change in ((p_model, False), (pi_model, True)):
            before = model.action_distribution(latent)[0][0, 3]
            after = model.action_distribution(changed)[0][0, 3]
            assert bool((before - after).abs().max() > 1e-4) == should_change


# ------------------------------------------------------------------ the ELBO

def brute_log_mixture(model, latent, actions, valid):
    """log sum_delta p(delta|z) N(u; mean_delta, Sigma_delta), skill by skill with torch.distributions."""
    means, stds = model.action_distribution(latent, valid)
    prior = torch.softmax(model.switcher(latent), -1)
    total = torch.zeros(latent.shape[:-1])
    for skill in range(model.cfg.n_skills):
        normal = torch.distributions.Normal(means[..., skill, :], stds[..., skill, :])
        total = total + prior[..., skill] * normal.log_prob(actions).sum(-1).exp()
    return total.log()


@pytest.mark.parametrize("head", ["pi", "p"])
def test_elbo_decomposition_equals_mixture_likelihood(head):
    model = make_model(head)
    obs, actions, mask = random_batch()
    noise = torch.randn(2, 3, 7, 3)                                        # S = 2 latent samples
    with torch.no_grad():
        terms = model.elbo_terms(obs, actions, mask, noise=noise)
        mean, std, _ = model.encode(obs)
        latent = mean + std * noise
        expected_mixture = brute_log_mixture(model, latent, actions, mask).mean(0)
        decoded_mean, decoded_std = model.decoder(latent)
        raw = torch.distributions.Normal(model.normalizer.inverse(decoded_mean),
                                         decoded_std * model.normalizer.std)
        expected_reconstruction = raw.log_prob(obs).sum(-1).mean(0)
        expected_kl = torch.distributions.kl_divergence(
            torch.distributions.Normal(mean, std), torch.distributions.Normal(0.0, 1.0)).sum(-1)
    valid = mask.float()
    # The identity: E_q[log N] - KL(q(delta) || p(delta|z)) = log sum_delta p(delta|z) N(u; ...).
    np.testing.assert_allclose((terms["action"] - terms["kl_skill"]).numpy(),
                               (expected_mixture * valid).numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(terms["action_mixture"].numpy(), (expected_mixture * valid).numpy(),
                               rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(terms["reconstruction"].numpy(), (expected_reconstruction * valid).numpy(),
                               rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(terms["kl_latent"].numpy(), (expected_kl * valid).numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(
        terms["elbo"].numpy(),
        (terms["reconstruction"] + terms["action_mixture"] - terms["kl_latent"]).numpy(), atol=1e-4)
    assert bool((terms["kl_skill"] >= -1e-6).all())
    # Padded steps contribute nothing.
    assert float(terms["elbo"][~mask].abs().max()) == 0.0


def test_skill_posterior_is_exact_bayes():
    model = make_model("pi")
    obs, actions, mask = random_batch(pad=False)
    with torch.no_grad():
        posterior = model.skill_posterior(obs, actions, mask)
        latent, _, _ = model.encode(obs)
        means, stds = model.action_distribution(latent, mask)
        prior = torch.softmax(model.switcher(latent), -1)
        likelihood = torch.distributions.Normal(means, stds).log_prob(actions[..., None, :]).sum(-1).exp()
        expected = prior * likelihood / (prior * likelihood).sum(-1, keepdim=True)
    np.testing.assert_allclose(posterior.numpy(), expected.numpy(), atol=1e-5)


def test_padding_content_and_length_do_not_change_valid_terms():
    model = make_model("pi")
    obs, actions, mask = random_batch()
    garbage_obs, garbage_actions = obs.clone(), actions.clone()
    garbage_obs[~mask] = float("nan")
    garbage_actions[~mask] = 1e6
    noise = torch.randn(1, 3, 7, 3)
    with torch.no_grad():
        clean = model.elbo_terms(obs, actions, mask, noise=noise)["elbo"]
        dirty = model.elbo_terms(garbage_obs, garbage_actions, mask, noise=noise)["elbo"]
        cropped = model.elbo_terms(obs[-1:, :3], actions[-1:, :3], mask[-1:, :3], noise=noise[:, -1:, :3])
    np.testing.assert_allclose(clean.numpy(), dirty.numpy(), atol=1e-6)
    np.testing.assert_allclose(clean[-1, :3].numpy(), cropped["elbo"][0].numpy(), atol=1e-5)


def test_mdn_and_bc_objectives():
    obs, actions, mask = random_batch()
    mdn = make_model("mdn")
    with torch.no_grad():
        terms = mdn.elbo_terms(obs, actions, mask)
        latent, _, _ = mdn.encode(obs)                                      # deterministic mean
        expected = brute_log_mixture(mdn, latent, actions, mask)
    np.testing.assert_allclose(terms["elbo"].numpy(), (expected * mask).numpy(), rtol=1e-5, atol=1e-5)
    bc = make_model("bc")
    with torch.no_grad():
        loss, parts = bc.loss(obs, actions, mask)
        latent, _, _ = bc.encode(obs)
        error = ((bc.skills(latent) - actions) ** 2).sum(-1)[mask].mean()
    assert math.isclose(float(loss), float(error), rel_tol=1e-5)
    assert math.isclose(parts["squared_error"], float(error), rel_tol=1e-5)


def test_gradients_reach_goals_and_both_gains():
    model = make_model("pi")
    obs, actions, mask = random_batch()
    loss, _ = model.loss(obs, actions, mask, generator=torch.Generator().manual_seed(0))
    loss.backward()
    for name in ("goals", "gain_p", "gain_i"):
        grad = getattr(model.skills, name).grad
        assert grad is not None and float(grad.abs().sum()) > 0, name
        assert bool(torch.isfinite(grad).all()), name
    for module in (model.encoder, model.decoder, model.switcher, model.action_std_head):
        assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in module.parameters())


# ------------------------------------------------------------------ the policy

def sweep_obs(steps=12):
    """Two rollouts whose first observation coordinate sweeps up then down: ``(2, 2 steps, 3)``."""
    sweep = torch.cat([torch.linspace(-3, 3, steps), torch.linspace(3, -3, steps)])
    obs = torch.zeros(2, 2 * steps, 3)
    obs[0, :, 0], obs[1, :, 0] = sweep, 0.7 * sweep
    obs[:, :, 2] = 1.0
    return obs


def switching_model(obs, window=3):
    """A pi model whose switcher splits latent dim 0 into thirds along ``obs``, so skills switch."""
    model = make_model("pi", obs_dim=3, act_dim=2, latent_dim=3, n_skills=3, window=window)
    with torch.no_grad():
        z0 = model.encode(obs)[0][..., 0].flatten()
        low, high = torch.quantile(z0, 0.33), torch.quantile(z0, 0.66)
        centre, half_width, sharpness = (low + high) / 2, (high - low) / 2, 20.0 / float(high - low)
        # logits: -a (z0 - c), a h, a (z0 - c): skill 0 below c - h, skill 2 above c + h.
        model.switcher.weight.zero_()
        model.switcher.weight[:, 0] = torch.tensor([-sharpness, 0.0, sharpness])
        model.switcher.bias.copy_(torch.stack([sharpness * centre, sharpness * half_width,
                                               -sharpness * centre]))
    return model


def expected_policy_actions(model, latents, labels, reset):
    goals = model.skills.goals.detach().numpy()
    gain_p = model.skills.gain_p.detach().numpy()
    gain_i = model.skills.gain_i.detach().numpy()
    window = model.cfg.integral_window
    integral = control_algebra.switching_window_integral(latents, labels, goals, window, reset=reset)
    g = goals[labels]
    return (np.einsum("btmd,btd->btm", gain_p[labels], g - latents)
            + window * np.einsum("btmd,btd->btm", gain_i[labels], integral))


@pytest.mark.parametrize("reset", [True, False])
def test_policy_resets_integrator_on_skill_switch(reset):
    obs = sweep_obs()
    model = switching_model(obs, window=3)
    policy = SkillPolicy(model, reset_window_on_switch=reset)
    policy.reset(2)
    actions, latents, skills = [], [], []
    for t in range(obs.shape[1]):
        actions.append(policy.act(obs[:, t].numpy()))
        latents.append(policy.last_latent)
        skills.append(policy.last_skill)
    actions, latents, skills = np.stack(actions, 1), np.stack(latents, 1), np.stack(skills, 1)
    n_switches = int((skills[:, 1:] != skills[:, :-1]).sum())
    assert n_switches >= 4, "the test sequence must switch skills"
    np.testing.assert_allclose(actions, expected_policy_actions(model, latents, skills, reset), atol=1e-5)
    other = expected_policy_actions(model, latents, skills, not reset)
    assert np.abs(actions - other).max() > 1e-3, "reset and no-reset must differ on this sequence"
    # The whole-sequence path gives the same actions and skills.
    predicted = model.predict(obs, reset_window_on_switch=reset)
    np.testing.assert_allclose(predicted["action"].numpy(), actions, atol=1e-5)
    np.testing.assert_array_equal(predicted["skill"].numpy(), skills)


def test_policy_with_lstm_carries_state_per_rollout():
    model = make_model("pi", use_lstm=True)
    obs, _, _ = random_batch(batch=3, steps=6, pad=False)
    policy = SkillPolicy(model)
    policy.reset(3)
    stepped = np.stack([policy.act(obs[:, t]) for t in range(6)], 1)
    np.testing.assert_allclose(stepped, model.predict(obs)["action"].numpy(), atol=1e-5)
    # A rollout's actions do not depend on the other rollouts in the batch.
    policy.reset(1)
    alone = np.stack([policy.act(obs[1:2, t]) for t in range(6)], 1)
    np.testing.assert_allclose(alone[0], stepped[1], atol=1e-5)
    # reset() clears the LSTM state: the same episode again gives the same actions.
    policy.reset(3)
    again = np.stack([policy.act(obs[:, t]) for t in range(6)], 1)
    np.testing.assert_array_equal(again, stepped)


@pytest.mark.parametrize("head", ["pi", "p", "mdn", "bc"])
def test_policy_interface_for_every_head(head):
    model = make_model(head)
    policy = SkillPolicy(model)
    policy.reset(4)
    obs = np.random.default_rng(0).normal(size=(4, 5))
    action = policy.act(obs)
    assert action.shape == (4, 2) and action.dtype == np.float32
    assert policy.last_latent.shape == (4, 3) and policy.last_skill.shape == (4,)
    predicted = model.predict(torch.tensor(obs, dtype=torch.float32)[:, None])
    np.testing.assert_allclose(action, predicted["action"][:, 0].numpy(), atol=1e-6)
    if head == "bc":
        latent, _, _ = model.encode(torch.tensor(obs, dtype=torch.float32)[:, None])
        np.testing.assert_allclose(action, model.skills(latent)[:, 0].detach().numpy(), atol=1e-6)
    else:
        assert policy.last_skill_probs.shape == (4, 4)
        np.testing.assert_array_equal(policy.last_skill, policy.last_skill_probs.argmax(-1))


# ------------------------------------------------------------------ bad input

def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="integral_window.*0"):
        ModelConfig(obs_dim=2, act_dim=2, integral_window=0)
    with pytest.raises(ValueError, match="n_skills.*0"):
        ModelConfig(obs_dim=2, act_dim=2, n_skills=0)
    with pytest.raises(ValueError, match="head.*'pid'"):
        ModelConfig(obs_dim=2, act_dim=2, head="pid")
    with pytest.raises(ValueError, match="window.*0"):
        window_sums(torch.zeros(1, 3, 2), 0)


def test_bad_sequences_raise_naming_the_value():
    obs, actions, mask = random_batch()
    with pytest.raises(ValueError, match=r"obs_dim=4.*\(3, 7, 5\)"):
        check_sequences(obs, actions, mask, obs_dim=4, act_dim=2)
    bad = obs.clone()
    bad[1, 2, 3] = float("nan")
    with pytest.raises(ValueError, match=r"nan at \[sequence 1, step 2, dim 3\]"):
        check_sequences(bad, actions, mask, obs_dim=5, act_dim=2)
    with pytest.raises(ValueError, match=r"actions \(B, T\) = \(2, 7\).*\(3, 7\)"):
        check_sequences(obs, actions[:2], mask, obs_dim=5, act_dim=2)
    with pytest.raises(ValueError, match=r"mask must have shape \(B, T\) = \(3, 7\), got \(3, 6\)"):
        check_sequences(obs, actions, mask[:, :6], obs_dim=5, act_dim=2)
    empty = mask.clone()
    empty[2] = False
    with pytest.raises(ValueError, match=r"sequences \[2\] have no valid step"):
        check_sequences(obs, actions, empty, obs_dim=5, act_dim=2)
    model = make_model("pi")
    with pytest.raises(ValueError, match=r"noise must have shape"):
        model.elbo_terms(obs, actions, mask, noise=torch.zeros(1, 3, 7, 2))


def test_policy_rejects_bad_observations():
    policy = SkillPolicy(make_model("pi"))
    with pytest.raises(ValueError, match="reset"):
        policy.act(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="batch_size.*0"):
        policy.reset(0)
    policy.reset(2)
    with pytest.raises(ValueError, match=r"obs_dim=5.*\(2, 4\)"):
        policy.act(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"B=2.*\(3, 5\)"):
        policy.act(np.zeros((3, 5)))
    bad = np.zeros((2, 5))
    bad[1, 4] = np.inf
    with pytest.raises(ValueError, match=r"inf at \[rollout 1, dim 4\]"):
        policy.act(bad)


# ------------------------------------- decoder std floor, categorical obs dims, KL weight

def _one_hot_batch(n_classes=2, seed=4):
    obs, actions, mask = random_batch(seed=seed)
    classes = torch.arange(obs.shape[0] * obs.shape[1]).reshape(obs.shape[:2]) % n_classes
    obs[..., -n_classes:] = torch.nn.functional.one_hot(classes, n_classes).float()
    return obs, actions, mask, classes


def test_reconstruction_with_categorical_dims_and_std_floor_matches_a_direct_density():
    model = make_model("pi", categorical_obs_dims=2, decoder_std_floor=0.05)
    with torch.no_grad():
        model.decoder.raw_std.copy_(torch.linspace(-60.0, 0.5, 5))   # first dim sits on the floor
    obs, actions, mask, classes = _one_hot_batch()
    noise = torch.randn(2, *obs.shape[:2], 3, generator=torch.Generator().manual_seed(9))
    terms = model.elbo_terms(obs, actions, mask, noise=noise)
    with torch.no_grad():
        mean, std, _ = model.encode(obs)
        decoded, decoded_std = model.decoder(mean + std * noise)
    assert decoded_std[0].item() == pytest.approx(0.05, abs=1e-7)
    expected = np.zeros(obs.shape[:2])
    for b in range(obs.shape[0]):
        for t in range(obs.shape[1]):
            for s in range(noise.shape[0]):
                # Gaussian dims: the density of the raw observation, N(inverse(mean), (s * std)^2).
                for k in range(3):
                    loc = decoded[s, b, t, k] * model.normalizer.std[k] + model.normalizer.mean[k]
                    scale = decoded_std[k] * model.normalizer.std[k]
                    expected[b, t] += torch.distributions.Normal(loc, scale).log_prob(obs[b, t, k]).item() / 2
                logits = decoded[s, b, t, 3:]
                expected[b, t] += (logits[classes[b, t]] - torch.logsumexp(logits, 0)).item() / 2
    expected *= mask.numpy()
    np.testing.assert_allclose(terms["reconstruction"].detach().numpy(), expected, rtol=1e-4, atol=1e-4)
    # The categorical part is a log-probability: at most 0 per step, whatever the decoder says.
    only_letter = make_model("pi", categorical_obs_dims=5)
    assert float(only_letter.elbo_terms(obs[..., :5] * 0 + torch.nn.functional.one_hot(
        classes, 5).float(), actions, mask)["reconstruction"].detach().max()) <= 0.0


def test_kl_weight_scales_only_the_latent_kl_and_defaults_give_the_paper_elbo():
    obs, actions, mask = random_batch()
    noise = torch.randn(1, *obs.shape[:2], 3, generator=torch.Generator().manual_seed(2))
    default = make_model("p")
    assert (default.cfg.kl_latent_weight, default.cfg.decoder_std_floor,
            default.cfg.categorical_obs_dims) == (1.0, 1e-3, 0)
    terms = default.elbo_terms(obs, actions, mask, noise=noise)
    torch.testing.assert_close(terms["elbo"], terms["reconstruction"] + terms["action"]
                               - terms["kl_latent"] - terms["kl_skill"])
    weighted = make_model("p", kl_latent_weight=0.25)        # same seed: same parameters
    weighted_terms = weighted.elbo_terms(obs, actions, mask, noise=noise)
    for name in ("reconstruction", "action", "kl_latent", "kl_skill"):
        torch.testing.assert_close(weighted_terms[name], terms[name])
    torch.testing.assert_close(weighted_terms["elbo"], terms["elbo"] + 0.75 * terms["kl_latent"])


def test_action_weight_scales_the_action_likelihood_and_defaults_to_the_paper_elbo():
    obs, actions, mask = random_batch()
    noise = torch.randn(1, *obs.shape[:2], 3, generator=torch.Generator().manual_seed(2))
    default = make_model("pi")
    assert default.cfg.action_weight == 1.0
    terms = default.elbo_terms(obs, actions, mask, noise=noise)
    weighted = make_model("pi", action_weight=10.0)          # same seed: same parameters
    weighted_terms = weighted.elbo_terms(obs, actions, mask, noise=noise)
    for name in ("reconstruction", "action", "kl_latent", "kl_skill", "action_mixture"):
        torch.testing.assert_close(weighted_terms[name], terms[name])
    # lambda multiplies action - kl_skill, i.e. log sum_delta p(delta|z) N(u; ...) (the identity).
    torch.testing.assert_close(weighted_terms["elbo"], terms["elbo"] + 9.0 * terms["action_mixture"],
                               rtol=1e-4, atol=1e-4)
    # The non-ELBO heads have no such term: their objective is unchanged.
    for head in ("mdn", "bc"):
        torch.testing.assert_close(make_model(head, action_weight=10.0).elbo_terms(obs, actions, mask)["elbo"],
                                   make_model(head).elbo_terms(obs, actions, mask)["elbo"])


def test_decode_goals_gives_class_probabilities_for_categorical_dims():
    model = make_model("pi", categorical_obs_dims=3)
    decoded = model.decode_goals()
    assert decoded.shape == (4, 5)
    torch.testing.assert_close(decoded[:, 2:].sum(-1), torch.ones(4))
    assert bool((decoded[:, 2:] > 0).all())
    raw, _ = model.decoder(model.skills.goals)
    torch.testing.assert_close(decoded[:, :2], model.normalizer.inverse(raw)[:, :2])


@pytest.mark.parametrize("field, value, match", [
    ("categorical_obs_dims", 1, "one-class"),
    ("categorical_obs_dims", 6, r"0..obs_dim=5, got 6"),
    ("categorical_obs_dims", -1, "got -1"),
    ("kl_latent_weight", -0.1, "kl_latent_weight.*-0.1"),
    ("kl_latent_weight", float("nan"), "kl_latent_weight"),
    ("decoder_std_floor", 0.0, "decoder_std_floor.*0.0"),
    ("action_weight", 0.0, "action_weight.*0.0"),
    ("action_weight", float("inf"), "action_weight"),
])
def test_new_model_settings_reject_bad_values(field, value, match):
    with pytest.raises(ValueError, match=match):
        ModelConfig(obs_dim=5, act_dim=2, **{field: value})


def test_window_reset_in_training_restarts_where_the_switchers_argmax_changes():
    obs, actions, mask = random_batch(batch=4, steps=9, pad=True)
    model = make_model("pi", window=3, window_reset_in_training=True)
    with torch.no_grad():                       # a switcher that changes skill along the sequence
        model.switcher.weight.mul_(20.0)
    noise = torch.randn((1, 4, 9, 3), generator=torch.Generator().manual_seed(5))
    terms = model.elbo_terms(obs, actions, mask, noise=noise)

    # The same terms by hand: restart the windows where argmax p(delta | z) of the sample changes.
    latent_mean, latent_std, _ = model.encode(obs)
    latent = latent_mean + latent_std * noise
    skill = model.skill_log_prior(latent).argmax(-1)
    starts = torch.zeros_like(skill, dtype=torch.bool)
    starts[..., 1:] = skill[..., 1:] != skill[..., :-1]
    assert bool(starts[mask[None]].any()), "the test sequence must switch skills"
    means, stds = model.action_distribution(latent, mask, starts)
    joint = model.skill_joint_log_prob(model.skill_log_prior(latent), actions, means, stds)
    expected = joint.logsumexp(-1)[0] * mask
    torch.testing.assert_close(terms["action_mixture"], expected)

    # Without the setting (Sec. III-C) the windows never restart, and the terms differ.
    model_no_reset = make_model("pi", window=3, window_reset_in_training=False)
    model_no_reset.load_state_dict(model.state_dict())
    plain = model_no_reset.elbo_terms(obs, actions, mask, noise=noise)
    assert (plain["action_mixture"] - terms["action_mixture"]).abs().max() > 1e-4
    with pytest.raises(ValueError, match="window_reset_in_training must be a bool"):
        make_model("pi", window_reset_in_training=1)
