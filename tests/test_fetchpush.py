"""FetchPush: env layout, fast stepping, scripted expert, demonstrations, noisy batched evaluation.

Every env step costs ~1 ms, so the episodes here are few; each check compares against the env's own
``step`` / ``is_success`` or a closed form, so it fails if the behaviour were wrong.
"""

import numpy as np
import pytest

from latentpi_lite.tasks.fetchpush import (
    demonstrations as fetchpush_demos, disturbances as fetchpush_disturbances, env as fetchpush_env,
    evaluation as fetchpush_eval, expert as fetchpush_expert
)


@pytest.fixture(scope="module")
def gym_env():
    env = fetchpush_env.make_env()
    yield env
    env.close()


def initial_goal_distance(gym_env, seed):
    obs, _ = gym_env.reset(seed=int(seed))
    return float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))


# ----------------------------------------------------------------------------------- seeds

def test_seed_ranges_are_disjoint_and_checked():
    fetchpush_env.check_seed_ranges_disjoint()
    for first in fetchpush_env.SEED_RANGES:
        for second in fetchpush_env.SEED_RANGES:
            if first is not second:
                assert not (set(range(first.start, first.start + 10)) & set(range(second.start, second.stop)))
                assert not first.overlaps(second)
    with pytest.raises(ValueError, match="overlap"):
        fetchpush_env.check_seed_ranges_disjoint((fetchpush_env.SeedRange("a", 0, 10), fetchpush_env.SeedRange("b", 9, 20)))
    fetchpush_env.check_seed_ranges_disjoint((fetchpush_env.SeedRange("a", 0, 10), fetchpush_env.SeedRange("b", 10, 20)))
    fetchpush_env.TRAIN_SEEDS.check(fetchpush_env.TRAIN_SEEDS.stop - 5, 5)
    with pytest.raises(ValueError, match="train"):
        fetchpush_env.TRAIN_SEEDS.check(fetchpush_env.TRAIN_SEEDS.stop - 5, 6)
    assert fetchpush_env.DEFAULT_TEST_SEED in fetchpush_env.TEST_SEEDS
    with pytest.raises(ValueError, match="validation"):
        fetchpush_demos.collect_demonstrations(1, seed=fetchpush_env.TRAIN_SEEDS.start, seed_range=fetchpush_env.VALIDATION_SEEDS)


# ----------------------------------------------------------------------- env and observation

def test_observation_layout_is_28d_with_goal_last(gym_env):
    obs, _ = gym_env.reset(seed=5)
    vector = fetchpush_env.policy_observation(obs)
    assert vector.shape == (fetchpush_env.OBS_DIM,) == (28,)
    np.testing.assert_array_equal(vector[:25], obs["observation"])
    np.testing.assert_array_equal(vector[25:], obs["desired_goal"])
    np.testing.assert_array_equal(vector[fetchpush_env.OBS_FIELDS["object_pos"]], obs["achieved_goal"])
    covered = np.concatenate([np.arange(28)[s] for s in fetchpush_env.OBS_FIELDS.values()])
    np.testing.assert_array_equal(np.sort(covered), np.arange(28))
    np.testing.assert_allclose(vector[fetchpush_env.OBS_FIELDS["object_rel_pos"]],
                               vector[fetchpush_env.OBS_FIELDS["object_pos"]] - vector[fetchpush_env.OBS_FIELDS["grip_pos"]])
    with pytest.raises(ValueError, match="observation dict"):
        fetchpush_env.policy_observation({"observation": np.zeros(25)})


def test_fast_batch_reproduces_env_step_exactly(gym_env):
    """FetchPushBatch's reader and stepper give the same numbers as gym's env.step, step by step."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, size=(fetchpush_env.EPISODE_STEPS, 3))     # beyond [-1, 1]: both clip
    batch = fetchpush_env.shared_batch(1)
    seed = 17
    obs, _ = gym_env.reset(seed=seed)
    fast = batch.reset([seed])
    np.testing.assert_array_equal(fast[0], fetchpush_env.policy_observation(obs))
    for t in range(fetchpush_env.EPISODE_STEPS):
        obs, _, _, truncated, info = gym_env.step(np.append(actions[t], 0.0))
        fast = batch.step(actions[t:t + 1])
        np.testing.assert_array_equal(fast[0], fetchpush_env.policy_observation(obs))   # bit for bit
        assert batch.success()[0] == bool(info["is_success"])
    assert truncated      # the env's own time limit agrees that an episode is 50 steps


# ---------------------------------------------------------------------------- scripted expert

def test_scripted_expert_succeeds_through_gym_env(gym_env):
    for seed in (fetchpush_env.VALIDATION_SEEDS.start, fetchpush_env.VALIDATION_SEEDS.start + 1, fetchpush_env.VALIDATION_SEEDS.start + 2):
        expert = fetchpush_expert.ScriptedExpert(fetchpush_expert.ExpertSettings.for_episode(seed))
        obs, _ = gym_env.reset(seed=seed)
        assert initial_goal_distance(gym_env, seed) > fetchpush_env.SUCCESS_DISTANCE_M   # not solved at start
        obs, _ = gym_env.reset(seed=seed)
        for _ in range(fetchpush_env.EPISODE_STEPS):
            action = expert.act(obs)
            assert action.shape == (4,) and action[3] == 0.0 and np.all(np.abs(action) <= 1)
            obs, _, _, _, info = gym_env.step(action)
        assert info["is_success"] == 1.0, seed


def test_expert_phases_from_geometry():
    settings = fetchpush_expert.stack_settings([fetchpush_expert.ExpertSettings()])
    goal = np.array([[1.5, 0.75, 0.425]])
    block = np.array([[1.3, 0.75, 0.425]])
    # low, behind the block on the block-goal line: push toward +x, no sideways motion
    action = fetchpush_expert.expert_actions(np.array([[1.26, 0.75, 0.42]]), block, goal, settings)[0]
    assert action[0] > 0.1 and abs(action[1]) < 1e-12
    # low beside the block: lift straight up first
    action = fetchpush_expert.expert_actions(np.array([[1.3, 0.80, 0.42]]), block, goal, settings)[0]
    assert action[2] > 0 and np.all(action[:2] == 0)
    # block already on the goal: hold still
    assert np.all(fetchpush_expert.expert_actions(np.array([[1.2, 0.7, 0.5]]), goal, goal, settings) == 0)


# ------------------------------------------------------------------------------ demonstrations

def test_collection_is_deterministic_and_keeps_only_successes(gym_env, monkeypatch):
    first_seed = fetchpush_env.TRAIN_SEEDS.start + 100
    doomed_seed = first_seed + 1
    assert initial_goal_distance(gym_env, doomed_seed) > fetchpush_env.SUCCESS_DISTANCE_M
    real_for_episode = fetchpush_expert.ExpertSettings.for_episode.__func__

    def sabotaged(cls, env_seed):      # a zero-gain expert never moves: that episode must fail
        settings = real_for_episode(cls, env_seed)
        return fetchpush_expert.ExpertSettings(**{**settings.__dict__, "gain": 0.0}) if env_seed == doomed_seed else settings

    monkeypatch.setattr(fetchpush_expert.ExpertSettings, "for_episode", classmethod(sabotaged))
    demos = fetchpush_demos.collect_demonstrations(3, seed=first_seed, batch_size=2)
    again = fetchpush_demos.collect_demonstrations(3, seed=first_seed, batch_size=3)   # other batching, same data
    for name in ("observations", "actions", "episode_ids", "episode_starts", "seeds", "expert_settings"):
        np.testing.assert_array_equal(getattr(demos, name), getattr(again, name), err_msg=name)
    assert demos.seeds.tolist() == [first_seed, first_seed + 2, first_seed + 3]
    assert demos.rejected_seeds.tolist() == [doomed_seed]
    assert demos.observations.shape == (3 * fetchpush_env.EPISODE_STEPS, 28) and demos.actions.shape == (150, 3)
    assert demos.episode_starts.tolist() == [0, 50, 100, 150]
    np.testing.assert_array_equal(np.bincount(demos.episode_ids), [50, 50, 50])
    names = fetchpush_expert.ExpertSettings.names()
    for e, seed in enumerate(demos.seeds):
        np.testing.assert_array_equal(demos.expert_settings[e], fetchpush_expert.ExpertSettings.for_episode(int(seed)).as_array())
    assert len(set(demos.expert_settings[:, names.index("gain")])) == 3          # varied per episode

    # every kept episode replays, through gym's env.step, to the stored observations and a success
    observations, actions = demos.padded()
    for e, seed in enumerate(demos.seeds):
        obs, _ = gym_env.reset(seed=int(seed))
        for t in range(fetchpush_env.EPISODE_STEPS):
            np.testing.assert_allclose(observations[e, t], fetchpush_env.policy_observation(obs), atol=1e-6)
            obs, _, _, _, info = gym_env.step(np.append(actions[e, t].astype(np.float64), 0.0))
        assert info["is_success"] == 1.0


@pytest.fixture(scope="module")
def small_demos():
    return fetchpush_demos.collect_demonstrations(2, seed=fetchpush_env.TRAIN_SEEDS.start + 300, batch_size=2)


def test_save_load_round_trip(small_demos, tmp_path):
    path = fetchpush_demos.save_demonstrations(small_demos, tmp_path / "demos.npz")
    loaded = fetchpush_demos.load_demonstrations(path)
    for name in ("observations", "actions", "episode_ids", "episode_starts", "seeds", "expert_settings",
                 "rejected_seeds"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(small_demos, name), err_msg=name)
    assert loaded.settings_names == small_demos.settings_names
    assert loaded.collection_seed == small_demos.collection_seed
    assert loaded.format_version == fetchpush_demos.FORMAT_VERSION
    assert loaded.versions["mujoco"].startswith("3.11") and "gymnasium-robotics" in loaded.versions
    assert not list(tmp_path.glob(".*.tmp"))                       # atomic write left nothing behind
    sub = loaded.subset([1])
    np.testing.assert_array_equal(sub.observations, loaded.observations[50:100])
    assert sub.seeds.tolist() == [loaded.seeds[1]] and sub.episode_ids.tolist() == [0] * 50


def _rewrite(path, **changes):
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays.update(changes)
    for name in [n for n, v in changes.items() if v is None]:
        del arrays[name]
    np.savez(path, **arrays)


def test_bad_demonstration_files_raise_naming_path_and_field(small_demos, tmp_path):
    good = fetchpush_demos.save_demonstrations(small_demos, tmp_path / "good.npz")
    with pytest.raises(ValueError, match="no such"):
        fetchpush_demos.load_demonstrations(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="junk.npz"):
        fetchpush_demos.load_demonstrations(junk)
    with pytest.raises(ValueError, match=r"\.npz"):
        fetchpush_demos.save_demonstrations(small_demos, tmp_path / "demos.pkl")
    cases = {
        "format_version": dict(format_version=np.array(fetchpush_demos.FORMAT_VERSION + 1)),
        "actions": dict(actions=np.zeros((100, 4), dtype=np.float32)),
        "observations": dict(observations=np.zeros((100, 25), dtype=np.float32)),
        "episode_starts": dict(episode_starts=np.array([0, 40, 100])),
        "episode_ids": dict(episode_ids=np.zeros(100, dtype=int)),
        "expert_settings": dict(expert_settings=np.zeros((3, len(fetchpush_expert.ExpertSettings.names())))),
        "seeds": dict(seeds=None),
    }
    for field_name, change in cases.items():
        path = tmp_path / f"bad_{field_name}.npz"
        path.write_bytes(good.read_bytes())
        _rewrite(path, **change)
        with pytest.raises(ValueError) as error:
            fetchpush_demos.load_demonstrations(path)
        assert str(path) in str(error.value) and field_name in str(error.value), (field_name, error.value)


# --------------------------------------------------------------------------------- evaluation

class OpenLoopPolicy:
    """Ignores its observations (records them): a fixed, deterministic action sequence."""

    def reset(self, batch_size):
        self.t, self.seen = 0, []

    def act(self, obs):
        self.seen.append(obs.copy())
        self.t += 1
        phase = 0.3 * self.t + np.arange(len(obs))[:, None]
        return np.concatenate([np.sin(phase), np.cos(phase), 0.5 * np.sin(2 * phase)], axis=1)


def test_noise_reaches_only_the_policy():
    policy = OpenLoopPolicy()
    clean = fetchpush_eval.evaluate(policy, 2, seed=fetchpush_env.TEST_SEEDS.start, obs_noise_std=0.0, batch_size=2, record=True)
    noisy = fetchpush_eval.evaluate(policy, 2, seed=fetchpush_env.TEST_SEEDS.start, obs_noise_std=0.05, batch_size=2, record=True)
    # the simulator never saw the noise: identical trajectories, outcomes
    np.testing.assert_array_equal(clean.observations, noisy.observations)
    np.testing.assert_array_equal(clean.actions, noisy.actions)
    np.testing.assert_array_equal(clean.success, noisy.success)
    # ... but the policy did, with the requested std, and the recorded view is what it got
    np.testing.assert_array_equal(np.stack(policy.seen, axis=1), noisy.policy_observations)
    assert noisy.policy_observations.dtype == np.float32
    np.testing.assert_allclose(clean.policy_observations, clean.observations[:, :-1].astype(np.float32))
    added = noisy.policy_observations - noisy.observations[:, :-1]
    assert abs(added.std() - 0.05) < 0.003 and abs(added.mean()) < 0.003
    # a policy that reads its observations is moved by the noise (the noise is not a no-op)
    expert_clean = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), 2, seed=fetchpush_env.TEST_SEEDS.start, batch_size=2, record=True)
    expert_noisy = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), 2, seed=fetchpush_env.TEST_SEEDS.start, obs_noise_std=0.05,
                               batch_size=2, record=True)
    assert not np.allclose(expert_clean.observations, expert_noisy.observations)


def test_episode_noise_independent_of_batching_and_scaled():
    noise = fetchpush_eval.episode_noise(1000, 3, 0.02)
    np.testing.assert_array_equal(noise[1], fetchpush_eval.episode_noise(1001, 1, 0.02)[0])
    np.testing.assert_allclose(fetchpush_eval.episode_noise(1000, 3, 0.05), noise * 2.5)
    assert noise.shape == (3, fetchpush_env.EPISODE_STEPS, fetchpush_env.OBS_DIM)
    assert not np.allclose(noise[0], noise[1])


def test_batched_evaluation_equals_one_by_one():
    seed, n = fetchpush_env.TEST_SEEDS.start + 10, 4
    kwargs = dict(n_episodes=n, seed=seed, obs_noise_std=0.02, record=True)
    together = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), batch_size=4, **kwargs)
    uneven = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), batch_size=3, **kwargs)
    alone = [fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), n_episodes=1, seed=seed + k, obs_noise_std=0.02,
                         batch_size=1, record=True) for k in range(n)]
    np.testing.assert_array_equal(together.seeds, seed + np.arange(n))
    np.testing.assert_array_equal(uneven.observations, together.observations)
    np.testing.assert_array_equal(uneven.success, together.success)
    for k in range(n):
        np.testing.assert_array_equal(alone[k].observations[0], together.observations[k])
        np.testing.assert_array_equal(alone[k].policy_observations[0], together.policy_observations[k])
        assert alone[k].success[0] == together.success[k]
        assert alone[k].final_distance[0] == together.final_distance[k]


def test_zero_policy_succeeds_exactly_where_the_block_starts_on_the_goal(gym_env):
    seed, n = fetchpush_env.TEST_SEEDS.start, 6
    result = fetchpush_eval.evaluate(fetchpush_eval.ZeroPolicy(), n, seed=seed, batch_size=3)
    expected = np.array([initial_goal_distance(gym_env, seed + k) < fetchpush_env.SUCCESS_DISTANCE_M for k in range(n)])
    np.testing.assert_array_equal(result.success, expected)
    assert result.success_rate == expected.mean() and result.success_percent == 100 * expected.mean()
    assert result.n_episodes == n and result.obs_noise_std == 0.0


def test_evaluate_rejects_bad_input():
    class WrongShape:
        def reset(self, batch_size):
            pass

        def act(self, obs):
            return np.zeros((len(obs), 4))

    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        fetchpush_eval.evaluate(WrongShape(), 2, batch_size=2)
    with pytest.raises(ValueError, match="obs_noise_std"):
        fetchpush_eval.evaluate(fetchpush_eval.ZeroPolicy(), 2, obs_noise_std=-0.1)
    with pytest.raises(ValueError, match="policy"):
        fetchpush_eval.evaluate(object(), 2)
    with pytest.raises(ValueError, match="seed"):
        fetchpush_eval.evaluate(fetchpush_eval.ZeroPolicy(), 2, seed=-1)
    with pytest.raises(ValueError, match="n_episodes"):
        fetchpush_eval.evaluate(fetchpush_eval.ZeroPolicy(), 0)


def test_noise_curve_uses_the_same_episodes_at_each_level():
    levels = (0.0, 0.03)
    curve = fetchpush_eval.evaluate_noise_curve(fetchpush_eval.ExpertPolicy(), levels, n_episodes=2, seed=fetchpush_env.TEST_SEEDS.start, batch_size=2)
    assert [r.obs_noise_std for r in curve] == list(levels)
    for result in curve:
        np.testing.assert_array_equal(result.seeds, fetchpush_env.TEST_SEEDS.start + np.arange(2))
    single = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), 2, seed=fetchpush_env.TEST_SEEDS.start, obs_noise_std=0.03, batch_size=2)
    np.testing.assert_array_equal(curve[1].final_distance, single.final_distance)


# ------------------------------------------------------------------------------ robustness AUC

def test_tasks_hold_no_noise_grid():
    # the grid is calibration data the experiments pass down (experiments/fetchpush/calibrated.py)
    assert not hasattr(fetchpush_eval, "NOISE_LEVELS")
    assert fetchpush_env.N_TEST_EPISODES == 100           # the paper's granularity, when a caller gives none


# ------------------------------------------------------------------ the noise protocol's channels

def test_noise_channel_scale_is_the_training_std_above_the_floor():
    rng = np.random.default_rng(0)
    stds = np.full(fetchpush_env.OBS_DIM, 0.05)
    stds[[5, 9, 27]] = [0.001, 0.0, 0.00316]            # below, constant, exactly at the floor: no noise
    observations = rng.normal(size=(4000, fetchpush_env.OBS_DIM)) * stds
    scale = fetchpush_eval.noise_channel_scale(observations)
    np.testing.assert_array_equal(np.flatnonzero(scale == 0), [5, 9, 27])
    np.testing.assert_allclose(scale[scale > 0], observations.std(axis=0)[scale > 0])
    no_floor = fetchpush_eval.noise_channel_scale(observations, floor=0.0)
    assert no_floor[27] > 0 and no_floor[5] > 0 and no_floor[9] == 0.0     # a constant channel never gets noise
    with pytest.raises(ValueError, match="shape"):
        fetchpush_eval.noise_channel_scale(observations[:, :25])
    with pytest.raises(ValueError, match="floor"):
        fetchpush_eval.noise_channel_scale(observations, floor=-1.0)


def test_noise_scale_sets_each_channels_std_and_spares_the_others():
    policy = OpenLoopPolicy()
    scale = np.zeros(fetchpush_env.OBS_DIM)
    scale[[0, 3, 25]] = [1.0, 2.0, 0.5]
    noisy = fetchpush_eval.evaluate(policy, 2, seed=fetchpush_env.TEST_SEEDS.start, obs_noise_std=0.01, batch_size=2, record=True,
                        noise_scale=scale)
    added = noisy.policy_observations - noisy.observations[:, :-1].astype(np.float32)
    np.testing.assert_array_equal(added[..., scale == 0], 0.0)           # untouched channels: exactly clean
    # the same standard normals as the unscaled noise, times each channel's scale
    expected = fetchpush_eval.episode_noise(fetchpush_env.TEST_SEEDS.start, 2, 0.01) * scale
    np.testing.assert_allclose(noisy.policy_observations,
                               (noisy.observations[:, :-1] + expected).astype(np.float32), atol=1e-7)
    with pytest.raises(ValueError, match="noise_scale"):
        fetchpush_eval.evaluate(policy, 2, noise_scale=np.ones(5))


# ---------------------------------------------------------------------------------- disturbances

class ConstantPolicy:
    """Sends a fixed per-episode command (B, 3), scaled by ``schedule(t)``."""

    def __init__(self, commands, schedule=lambda t: 1.0):
        self.commands, self.schedule = np.asarray(commands), schedule

    def reset(self, batch_size):
        self.t = 0

    def act(self, obs):
        action = self.commands[: len(obs)] * self.schedule(self.t)
        self.t += 1
        return action


def test_episode_directions_are_unit_and_fixed_per_seed():
    seeds = fetchpush_env.TEST_SEEDS.start + np.arange(100)
    directions = fetchpush_disturbances.episode_directions(seeds)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    np.testing.assert_array_equal(directions[7], fetchpush_disturbances.episode_directions([seeds[7]])[0])
    angles = np.arctan2(directions[:, 1], directions[:, 0])
    assert np.histogram(angles, bins=4, range=(-np.pi, np.pi))[0].min() >= 20     # every quadrant, evenly


def test_disturbance_levels_are_checked():
    assert set(fetchpush_disturbances.DISTURBANCE_LEVELS) == set(fetchpush_disturbances.DISTURBANCE_KINDS) == {"actuation_bias", "actuation_drift",
                                                                        "sensor_offset"}
    assert all(len(levels) >= 3 for levels in fetchpush_disturbances.DISTURBANCE_LEVELS.values())
    assert fetchpush_disturbances.check_disturbance_levels({"sensor_offset": [0.01, 0.02], "actuation_bias": (1,)}) == {
        "actuation_bias": (1.0,), "sensor_offset": (0.01, 0.02)}          # the kinds' order, floats
    for bad in ({"wind": (0.1,)}, {"actuation_bias": ()}, {"actuation_bias": (0.2, 0.1)},
                {"sensor_offset": (0.0, 0.1)}, {"sensor_offset": (float("nan"),)}, [("actuation_bias", (0.1,))]):
        with pytest.raises(ValueError):
            fetchpush_disturbances.check_disturbance_levels(bad)
    with pytest.raises(ValueError, match="kind"):
        fetchpush_disturbances.Disturbance("wind", 0.1)
    with pytest.raises(ValueError, match="level"):
        fetchpush_disturbances.Disturbance("actuation_bias", -0.1)


def test_actuation_bias_and_drift_reach_the_simulator_as_commands():
    """Zero commands under a bias (drift) drive the robot exactly as commanding the bias (drift) would."""
    seed, n = fetchpush_env.TEST_SEEDS.start + 3, 3
    commands = np.zeros((n, 3))
    commands[:, :2] = fetchpush_disturbances.episode_directions(seed + np.arange(n))
    for kind, schedule in (("actuation_bias", lambda t: 0.3), ("actuation_drift", lambda t: 0.3 * t / 49)):
        disturbed = fetchpush_eval.evaluate(fetchpush_eval.ZeroPolicy(), n, seed=seed, batch_size=2, record=True,
                                disturbance=fetchpush_disturbances.Disturbance(kind, 0.3))
        commanded = fetchpush_eval.evaluate(ConstantPolicy(commands, schedule), n, seed=seed, batch_size=3, record=True)
        np.testing.assert_array_equal(disturbed.observations, commanded.observations, err_msg=kind)
        np.testing.assert_array_equal(disturbed.actions, 0.0)             # recorded: the policy's own actions
        # the policy saw the clean observations: the disturbance is not in what it reads
        np.testing.assert_array_equal(disturbed.policy_observations, disturbed.observations[:, :-1].astype(np.float32))
        assert disturbed.disturbance == fetchpush_disturbances.Disturbance(kind, 0.3)
    moved = np.linalg.norm(disturbed.observations[:, -1, 0:2] - disturbed.observations[:, 0, 0:2], axis=1)
    assert np.all(moved > 0.05)                                  # the gripper drifted several cm


def test_sensor_offset_shifts_the_block_and_goal_the_policy_sees():
    seed, n, level = fetchpush_env.TEST_SEEDS.start, 2, 0.02
    policy = OpenLoopPolicy()
    clean = fetchpush_eval.evaluate(policy, n, seed=seed, batch_size=2, record=True)
    shifted = fetchpush_eval.evaluate(policy, n, seed=seed, batch_size=2, record=True,
                          disturbance=fetchpush_disturbances.Disturbance("sensor_offset", level))
    np.testing.assert_array_equal(clean.observations, shifted.observations)      # the simulator never saw it
    added = shifted.policy_observations.astype(np.float64) - shifted.observations[:, :-1]
    directions = fetchpush_disturbances.episode_directions(seed + np.arange(n))
    for axis, channels in enumerate(fetchpush_disturbances.SENSOR_OFFSET_CHANNELS):
        np.testing.assert_allclose(added[..., list(channels)],
                                   np.broadcast_to(level * directions[:, None, axis:axis + 1], (n, 50, 3)), atol=1e-6)
    assert fetchpush_disturbances.SENSOR_OFFSET_CHANNELS == ((3, 6, 25), (4, 7, 26))    # block, block - gripper, goal: x then y
    others = np.setdiff1d(np.arange(fetchpush_env.OBS_DIM), np.ravel(fetchpush_disturbances.SENSOR_OFFSET_CHANNELS))
    np.testing.assert_allclose(added[..., others], 0.0, atol=1e-6)   # gripper, heights, velocities untouched
    # a policy that reads the block moves differently when it sees the block elsewhere
    expert = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), n, seed=seed, batch_size=2, record=True,
                         disturbance=fetchpush_disturbances.Disturbance("sensor_offset", 0.05))
    assert not np.allclose(expert.observations, fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), n, seed=seed, batch_size=2,
                                                             record=True).observations)


def test_evaluate_disturbances_runs_each_kind_and_level_batch_independently():
    levels = {"actuation_bias": (0.2,), "sensor_offset": (0.01, 0.03)}
    results = fetchpush_eval.evaluate_disturbances(fetchpush_eval.ExpertPolicy(), levels, n_episodes=3, seed=fetchpush_env.TEST_SEEDS.start, batch_size=3)
    assert list(results) == ["actuation_bias", "sensor_offset"] and [len(r) for r in results.values()] == [1, 2]
    assert [r.disturbance.level for r in results["sensor_offset"]] == [0.01, 0.03]
    one_by_one = fetchpush_eval.evaluate(fetchpush_eval.ExpertPolicy(), 3, seed=fetchpush_env.TEST_SEEDS.start, batch_size=1,
                             disturbance=fetchpush_disturbances.Disturbance("sensor_offset", 0.03))
    np.testing.assert_array_equal(one_by_one.final_distance, results["sensor_offset"][1].final_distance)
    with pytest.raises(ValueError, match="disturbance"):
        fetchpush_eval.evaluate(fetchpush_eval.ZeroPolicy(), 2, disturbance=("actuation_bias", 0.1))
