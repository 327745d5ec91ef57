"""The trainer (latentpi_lite.core.train) and the synthetic point-mass task (latentpi_lite.tasks.synthetic)."""

import itertools
import json

import numpy as np
import pytest
import torch

from latentpi_lite.tasks import synthetic
from latentpi_lite import config
from latentpi_lite.core.model import SwitchingSkillModel
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import Trainer, TrainConfig

TINY = dict(latent_dim=3, n_skills=3, integral_window=3, encoder_hidden=(16,), decoder_hidden=(16,),
            lstm_hidden=8)


def padded_data(n=10, steps=8, obs_dim=4, act_dim=2, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, steps, obs_dim))
    actions = np.tanh(obs[..., :act_dim] + 0.1 * rng.normal(size=(n, steps, act_dim)))
    lengths = rng.integers(3, steps + 1, size=n)
    mask = np.arange(steps)[None] < lengths[:, None]
    return obs, actions, mask


def tiny_trainer(head="pi", seed=0, epochs=3, **model_kw):
    cfg = ModelConfig(obs_dim=4, act_dim=2, head=head, **{**TINY, **model_kw})
    return Trainer(cfg, TrainConfig(max_epochs=epochs, patience=epochs, batch_size=4, seed=seed,
                                    learning_rate=3e-3))


def parameters(trainer):
    return {name: value.detach().clone() for name, value in trainer.model.state_dict().items()}


@pytest.mark.parametrize("head", ["pi", "p", "mdn", "bc"])
def test_same_seed_same_parameters_different_seed_different(head):
    obs, actions, mask = padded_data()
    runs = []
    for seed in (0, 0, 1):
        trainer = tiny_trainer(head, seed=seed)
        trainer.fit(obs, actions, mask)
        runs.append(parameters(trainer))
    assert runs[0].keys() == runs[1].keys()
    for name in runs[0]:
        assert torch.equal(runs[0][name], runs[1][name]), name
    assert any(not torch.equal(runs[0][name], runs[2][name]) for name in runs[0] if name.endswith("weight"))


def test_lstm_model_trains_on_padded_sequences():
    obs, actions, mask = padded_data()
    trainer = tiny_trainer("pi", epochs=2, use_lstm=True)
    history = trainer.fit(obs, actions, mask)
    assert len(history.train_loss) == 2 and all(np.isfinite(history.train_loss))


def test_loss_falls_and_best_epoch_is_restored():
    obs, actions, mask = padded_data(n=24)
    trainer = tiny_trainer("pi", epochs=15)
    history = trainer.fit(obs, actions, mask)
    assert history.train_loss[-1] < history.train_loss[0] - 0.5
    assert history.n_val == 2 and history.n_train == 22 and len(history.val_indices) == 2
    # The parameters kept are the best epoch's: re-evaluating the held-out split gives its loss.
    held_out = history.val_indices
    again = trainer.evaluate(obs[held_out], actions[held_out], mask[held_out])
    assert again["elbo"] == pytest.approx(-history.best_val_loss, rel=1e-6)
    assert history.best_val_loss == min(history.val_loss)


def test_early_stopping_stops_after_patience_epochs_without_gain():
    obs, actions, mask = padded_data(n=12)
    cfg = ModelConfig(obs_dim=4, act_dim=2, head="p", **TINY)
    # A learning rate this large makes the validation loss jump about; patience 1 stops at the
    # first epoch that does not improve.
    trainer = Trainer(cfg, TrainConfig(max_epochs=50, patience=1, batch_size=4, learning_rate=0.5))
    history = trainer.fit(obs, actions, mask)
    assert history.stopped_early and len(history.val_loss) < 50
    assert history.val_loss[-1] > history.best_val_loss
    assert all(b < a for a, b in zip(history.val_loss[:-1], history.val_loss[1:-1]))
    # The best epoch's parameters, not the last epoch's, are kept.
    held_out = history.val_indices
    again = trainer.evaluate(obs[held_out], actions[held_out], mask[held_out])
    assert again["elbo"] == pytest.approx(-history.best_val_loss, rel=1e-6)


def test_normalisation_uses_training_split_only():
    obs, actions, mask = padded_data(n=20)
    trainer = tiny_trainer("p", epochs=1)
    history = trainer.fit(obs, actions, mask)
    train_rows = np.setdiff1d(np.arange(20), history.val_indices)
    steps = obs[train_rows][mask[train_rows]]                               # (n_valid, obs_dim)
    np.testing.assert_allclose(trainer.model.normalizer.mean.numpy(), steps.mean(0), atol=1e-5)
    np.testing.assert_allclose(trainer.model.normalizer.std.numpy(), steps.std(0), atol=1e-5)


def test_padding_content_does_not_change_training():
    obs, actions, mask = padded_data()
    dirty_obs, dirty_actions = obs.copy(), actions.copy()
    dirty_obs[~mask], dirty_actions[~mask] = np.nan, 1e9
    first, second = tiny_trainer(), tiny_trainer()
    first.fit(obs, actions, mask)
    second.fit(dirty_obs, dirty_actions, mask)
    for name, value in parameters(first).items():
        assert torch.equal(value, parameters(second)[name]), name


@pytest.mark.parametrize("head", ["pi", "mdn", "bc"])
def test_save_load_round_trips_exactly(tmp_path, head):
    obs, actions, mask = padded_data()
    trainer = tiny_trainer(head, use_lstm=head == "pi")
    trainer.fit(obs, actions, mask)
    path = trainer.save(tmp_path / "model.pt")
    assert json.loads((tmp_path / "model.pt.json").read_text())["model_config"]["head"] == head
    loaded = Trainer.load(path)
    assert loaded.model_config == trainer.model_config and loaded.train_config == trainer.train_config
    assert loaded.history.val_loss == trainer.history.val_loss
    for name, value in parameters(trainer).items():
        assert torch.equal(value, parameters(loaded)[name]), name
    actions_before, actions_after = [], []
    for policy, store in ((trainer.policy(), actions_before), (loaded.policy(), actions_after)):
        policy.reset(3)
        for t in range(6):
            store.append(policy.act(obs[:3, t]))
    np.testing.assert_array_equal(np.stack(actions_before), np.stack(actions_after))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt", "model.pt.json"]  # no temp files


def test_bad_input_raises_value_error(tmp_path):
    obs, actions, mask = padded_data()
    trainer = tiny_trainer()
    with pytest.raises(ValueError, match=r"obs_dim=4.*\(10, 8, 5\)"):
        trainer.fit(np.zeros((10, 8, 5)), actions, mask)
    with pytest.raises(ValueError, match=r"actions \(B, T\) = \(9, 8\)"):
        trainer.fit(obs, actions[:9], mask)
    bad = obs.copy()
    bad[0, 0, 1] = np.nan
    with pytest.raises(ValueError, match="nan"):
        trainer.fit(bad, actions, mask)
    with pytest.raises(ValueError, match="learning_rate.*-1"):
        TrainConfig(learning_rate=-1)
    with pytest.raises(ValueError, match="val_fraction.*1.5"):
        TrainConfig(val_fraction=1.5)
    with pytest.raises(ValueError, match="no saved model"):
        Trainer.load(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="must be a ModelConfig"):
        Trainer({"obs_dim": 4})


# ------------------------------------------------------------------ the synthetic task

def test_expert_follows_the_pi_formula_and_switches_in_order():
    task = synthetic.PointMassTask()
    runs = synthetic.demonstrations(task, n_episodes=6, seed=0, n_steps=(20, 30))
    assert runs.obs.shape == (6, 30, 2) and runs.mask[:, :20].all()
    for episode in range(6):
        positions = runs.positions[episode]
        for t in range(30):
            skill = task.skill_of(positions[t])
            past = positions[max(0, t - task.window + 1): t + 1]
            expected = (task.gain_p[skill] * (task.goals[skill] - positions[t])
                        + task.gain_i[skill] * (task.goals[skill] - past).sum(0))
            np.testing.assert_allclose(runs.actions[episode, t], expected, atol=1e-12)
            assert runs.skills[episode, t] == skill
            if t + 1 < 30:
                np.testing.assert_allclose(
                    positions[t + 1], positions[t] + task.dt * (expected + runs.disturbances[episode]))
        labels = runs.skills[episode][runs.mask[episode]]
        assert labels[0] == 0 and np.all(np.diff(labels) >= 0), "skills run 0, 1, 2 in order"
    assert np.all(np.linalg.norm(runs.disturbances, axis=1) <= task.disturbance_max)
    again = synthetic.demonstrations(task, n_episodes=6, seed=0, n_steps=(20, 30))
    np.testing.assert_array_equal(again.obs, runs.obs)


def test_match_skills_equals_best_permutation_by_brute_force():
    rng = np.random.default_rng(0)
    true = rng.integers(0, 3, size=200)
    predicted = np.where(rng.uniform(size=200) < 0.7, (true + 1) % 3, rng.integers(0, 3, size=200))
    accuracy, mapping = synthetic.match_skills(predicted, true, 3, 3)
    best = max(np.mean(np.array(perm)[true] == predicted) for perm in itertools.permutations(range(3)))
    assert accuracy == pytest.approx(best)
    np.testing.assert_array_equal(mapping, [1, 2, 0])
    assert synthetic.chance_accuracy(predicted, true, 3, 3) < accuracy - 0.2
    # More predicted skills than true ones: unmatched predictions count as wrong.
    accuracy_4, mapping_4 = synthetic.match_skills(np.where(true == 0, 3, true), true, 4, 3)
    assert accuracy_4 == 1.0 and mapping_4[0] == 3


def test_select_by_action_keeps_the_epoch_with_the_best_validation_action_term():
    obs, actions, mask = padded_data(n=24)
    by_loss = tiny_trainer("pi", epochs=12)
    history_loss = by_loss.fit(obs, actions, mask)
    cfg = ModelConfig(obs_dim=4, act_dim=2, head="pi", **TINY)
    by_action = Trainer(cfg, TrainConfig(max_epochs=12, patience=12, batch_size=4, seed=0,
                                         learning_rate=3e-3, select_by="action"))
    history = by_action.fit(obs, actions, mask)
    # Same seed, same run: only the kept epoch can differ.
    assert history.val_loss == history_loss.val_loss
    action_losses = [-terms["action_mixture"] for terms in history.val_terms]
    assert history.best_epoch == int(np.argmin(action_losses))
    assert history.best_val_loss == pytest.approx(min(action_losses))
    assert history_loss.best_epoch == int(np.argmin(history_loss.val_loss))
    held_out = history.val_indices
    again = by_action.evaluate(obs[held_out], actions[held_out], mask[held_out])
    assert -again["action_mixture"] == pytest.approx(history.best_val_loss, rel=1e-6)
    with pytest.raises(ValueError, match="select_by"):
        TrainConfig(select_by="accuracy")


@pytest.mark.parametrize("head", ["pi", "p", "mdn", "bc"])
def test_bf16_loss_and_gradients_agree_with_fp32(head):
    """On a fixed batch, bf16 autocast (networks in bfloat16; heads, likelihoods and KLs in fp32)
    gives the fp32 loss within 0.1 % and its gradient within 5 % (relative L2), cosine > 0.999."""
    config.set_seed(0)
    cfg = ModelConfig(obs_dim=28, act_dim=3, head=head, n_skills=5, latent_dim=8, encoder_hidden=(64, 64),
                      decoder_hidden=(64,), integral_window=3)
    model = SwitchingSkillModel(cfg)
    generator = torch.Generator().manual_seed(1)
    obs = torch.randn(16, 20, 28, generator=generator)
    actions = torch.tanh(torch.randn(16, 20, 3, generator=generator))
    mask = torch.ones(16, 20, dtype=torch.bool)
    mask[::3, 15:] = False
    model.normalizer.fit(obs, mask)
    noise = torch.randn(1, 16, 20, 8, generator=generator)

    def loss_and_gradient(bf16: bool):
        model.zero_grad()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss, _ = model.loss(obs, actions, mask, noise=noise)
        assert loss.dtype == torch.float32                          # reductions stay fp32
        loss.backward()
        return float(loss.detach()), torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None])

    loss32, grad32 = loss_and_gradient(False)
    loss16, grad16 = loss_and_gradient(True)
    assert loss16 != loss32                                         # bf16 did run somewhere
    assert abs(loss16 - loss32) <= 1e-3 * abs(loss32)
    assert float((grad16 - grad32).norm() / grad32.norm()) < 0.05
    assert float(torch.nn.functional.cosine_similarity(grad16, grad32, dim=0)) > 0.999


def test_precision_setting_resolves_and_is_recorded():
    from latentpi_lite.core.devices import native_bf16

    cpu = torch.device("cpu")
    assert TrainConfig(precision="auto").resolved_precision(cpu) == ("bf16" if native_bf16(cpu) else "fp32")
    assert TrainConfig().resolved_precision(cpu) == "fp32"            # the default keeps the fp32 numbers
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="fp16")
    obs = np.random.default_rng(0).normal(size=(6, 5, 4))
    actions = np.tanh(obs[..., :2])
    mask = np.ones((6, 5), dtype=bool)
    model_config = ModelConfig(obs_dim=4, act_dim=2, head="pi", latent_dim=2, n_skills=2, encoder_hidden=(8,),
                               decoder_hidden=(8,))
    trainer = Trainer(model_config, TrainConfig(max_epochs=2, patience=2, precision="bf16", device="cpu"))
    history = trainer.fit(obs, actions, mask)
    assert history.precision == "bf16" and np.all(np.isfinite(history.train_loss))


def test_learning_rate_schedule_warms_up_then_decays_to_zero():
    from latentpi_lite.core.train import learning_rate_factor

    assert [learning_rate_factor("constant", step, 10) for step in range(10)] == [1.0] * 10
    factors = [learning_rate_factor("cosine", step, 10, warmup_fraction=0.2) for step in range(10)]
    assert factors[:2] == [0.5, 1.0]                                  # linear warm-up over 2 updates
    assert factors[2] == 1.0 and factors[-1] == pytest.approx(0.0, abs=1e-12)
    assert all(a >= b for a, b in zip(factors[2:], factors[3:]))     # then a monotone cosine decay
    assert learning_rate_factor("cosine", 0, 1) == 1.0                # a single update: the base rate
    with pytest.raises(ValueError, match="schedule"):
        learning_rate_factor("step", 0, 10)
    with pytest.raises(ValueError, match="update"):
        learning_rate_factor("cosine", 10, 10)
    with pytest.raises(ValueError, match="warmup_fraction"):
        TrainConfig(warmup_fraction=1.0)
    with pytest.raises(ValueError, match="schedule"):
        TrainConfig(schedule="linear")


def test_a_cosine_schedule_is_applied_and_recorded_and_constant_is_untouched():
    obs = np.random.default_rng(0).normal(size=(12, 5, 4))
    actions = np.tanh(obs[..., :2])
    mask = np.ones((12, 5), dtype=bool)
    model_config = ModelConfig(obs_dim=4, act_dim=2, head="p", latent_dim=2, n_skills=2, encoder_hidden=(8,),
                               decoder_hidden=(8,))
    base = dict(learning_rate=1e-2, batch_size=4, max_epochs=4, patience=4, device="cpu", val_fraction=0.25)
    cosine = Trainer(model_config, TrainConfig(**base, schedule="cosine", warmup_fraction=0.25)).fit(obs, actions, mask)
    constant = Trainer(model_config, TrainConfig(**base)).fit(obs, actions, mask)
    assert constant.learning_rates == [1e-2] * 4
    # 9 training sequences in batches of 4: 3 updates per epoch, 12 planned, 3 of warm-up
    assert cosine.learning_rates[0] == pytest.approx(1e-2)          # the warm-up's last update
    assert cosine.learning_rates[-1] == pytest.approx(0.0, abs=1e-12)
    assert cosine.learning_rates == sorted(cosine.learning_rates, reverse=True)
    assert cosine.train_loss != constant.train_loss


def test_snapshots_hold_the_parameters_after_each_listed_update_count():
    """n = 10 sequences, 1 held out, batch 4: 3 updates an epoch; snapshots at 2, 3 and 7 of 9."""
    obs, actions, mask = padded_data()
    trainer = tiny_trainer(epochs=3)
    trainer.fit(obs, actions, mask, snapshots=(2, 3, 7, 50))
    assert sorted(trainer.snapshots) == [2, 3, 7]                  # 50 is never reached
    # A run stopped after 1 epoch (3 updates) ends with the parameters of the snapshot at 3.
    short = tiny_trainer(epochs=1)
    short.fit(obs, actions, mask)
    final = {name: tensor for name, tensor in short.model.state_dict().items()}
    for name, tensor in trainer.snapshots[3].items():
        assert torch.equal(tensor, final[name].cpu()), name
    assert not all(torch.equal(trainer.snapshots[2][name], trainer.snapshots[7][name])
                   for name in trainer.snapshots[2])
    # Snapshots are copies: training on does not change them.
    before = {name: tensor.clone() for name, tensor in trainer.snapshots[2].items()}
    trainer.fit(obs, actions, mask)
    assert trainer.snapshots == {}
    assert all(torch.equal(before[name], tensor) for name, tensor in before.items())
    for bad in ((0,), (1.5,), ("2",), 3, "12"):
        with pytest.raises(ValueError, match="snapshots"):
            tiny_trainer().fit(obs, actions, mask, snapshots=bad)


def test_normaliser_std_floor_raises_small_stds_only():
    from latentpi_lite.core.networks import ObservationNormalizer

    obs = torch.zeros(2, 50, 3)
    obs[..., 0] = torch.linspace(0, 1, 100).reshape(2, 50)         # std ~0.29
    obs[..., 1] = torch.linspace(0, 1e-4, 100).reshape(2, 50)      # std ~2.9e-5: below the floor
    mask = torch.ones(2, 50, dtype=torch.bool)                     # channel 2 constant
    plain, floored = ObservationNormalizer(3), ObservationNormalizer(3, std_floor=0.003)
    plain.fit(obs, mask)
    floored.fit(obs, mask)
    assert torch.allclose(plain.std[0], floored.std[0]) and float(plain.std[1]) < 1e-4
    assert float(floored.std[1]) == pytest.approx(0.003) and float(floored.std[2]) == 1.0 == float(plain.std[2])
    assert float(floored(obs)[..., 1].abs().max()) < 0.05            # sub-floor jitter stays near 0
    cfg = ModelConfig(obs_dim=3, act_dim=2, normalizer_std_floor=0.003, **TINY)
    assert SwitchingSkillModel(cfg).normalizer.std_floor == 0.003
    for bad in (-1.0, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match="normalizer_std_floor"):
            ModelConfig(obs_dim=3, act_dim=2, normalizer_std_floor=bad)


def test_max_updates_caps_the_run_at_whole_epochs_and_sets_the_schedule_span():
    """9 training sequences in batches of 4: 3 updates an epoch; 5 updates -> 2 epochs."""
    obs, actions, mask = padded_data()
    cfg = ModelConfig(obs_dim=4, act_dim=2, head="p", **TINY)
    trainer = Trainer(cfg, TrainConfig(max_epochs=50, patience=50, batch_size=4, max_updates=5,
                                       schedule="cosine"))
    history = trainer.fit(obs, actions, mask)
    assert len(history.train_loss) == 2
    assert history.learning_rates[-1] == pytest.approx(0.0, abs=1e-12)    # the decay spans the 6 updates
    unlimited = Trainer(cfg, TrainConfig(max_epochs=3, patience=3, batch_size=4)).fit(obs, actions, mask)
    assert len(unlimited.train_loss) == 3
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="max_updates"):
            TrainConfig(max_updates=bad)


@pytest.mark.parametrize("head", ["pi", "bc"])
def test_a_parameter_average_is_validated_kept_and_snapshotted(head):
    """ema_decay: the kept parameters are the average's at the best epoch (not the raw ones), the
    snapshots hold both, and the average lags the raw parameters by the decay."""
    obs, actions, mask = padded_data()
    cfg = ModelConfig(obs_dim=4, act_dim=2, head=head, **TINY)
    trainer = Trainer(cfg, TrainConfig(max_epochs=4, patience=4, batch_size=4, learning_rate=3e-3, ema_decay=0.9))
    trainer.fit(obs, actions, mask, snapshots=(3, 12))
    assert sorted(trainer.ema_snapshots) == sorted(trainer.snapshots) == [3, 12]
    raw, average = trainer.snapshots[12], trainer.ema_snapshots[12]
    weights = [name for name in raw if raw[name].is_floating_point() and raw[name].ndim == 2]
    assert all(not torch.equal(raw[name], average[name]) for name in weights)
    assert all(torch.equal(raw[name], average[name]) for name in raw if "normalizer" in name)  # fixed buffers
    kept = trainer.model.state_dict()
    if trainer.history.best_epoch == 3:                                   # the last epoch = update 12
        assert all(torch.equal(kept[name].cpu(), average[name]) for name in weights)
    # The kept epoch's validation score is the average's, re-evaluated on the kept model.
    val = trainer.history.val_indices
    again = trainer.evaluate(obs[val], actions[val], mask[val])
    assert -again["elbo"] == pytest.approx(trainer.history.val_loss[trainer.history.best_epoch], rel=1e-5)
    plain = Trainer(cfg, TrainConfig(max_epochs=4, patience=4, batch_size=4, learning_rate=3e-3))
    plain.fit(obs, actions, mask, snapshots=(12,))
    assert plain.ema_snapshots == {} and all(torch.equal(plain.snapshots[12][n], raw[n]) for n in raw)
    with pytest.raises(ValueError, match="ema_decay"):
        TrainConfig(ema_decay=1.0)
