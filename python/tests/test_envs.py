"""bodyhand.envs.make as a Gymnasium vector environment: random actions over two
episodes with a fixed seed give the same observations twice."""

import gymnasium as gym
import numpy as np
import pytest

import bodyhand


def rollout(env, seed, episodes=2, max_steps=2000):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [obs.copy()]
    rewards = []
    finished = np.zeros(env.num_envs, dtype=int)
    steps = 0
    while finished.min() < episodes and steps < max_steps:
        action = rng.uniform(-1.0, 1.0, size=env.action_space.shape).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        assert obs.shape == (env.num_envs,) + env.single_observation_space.shape and obs.dtype == np.float32
        assert np.all(np.isfinite(obs)) and info["critic_obs"].shape[0] == env.num_envs
        finished += terminated | truncated
        trace.append(obs.copy())
        rewards.append(reward.copy())
        steps += 1
    return np.stack(trace), np.stack(rewards), finished


@pytest.mark.parametrize("task", ["residual", "tracker"])
def test_fixed_seed_reproducible(task, corpus):
    env = bodyhand.envs.make(task, num_envs=3, corpus=str(corpus))
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.single_action_space.shape == (len(env.action_names),)
    a, ra, done_a = rollout(env, seed=11)
    assert done_a.min() >= 2, "every environment ran two episodes"
    b, rb, _ = rollout(env, seed=11)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    c, _, _ = rollout(env, seed=12)
    assert not np.array_equal(a[: len(c)][:5], c[:5])


def test_state_round_trip(corpus):
    env = bodyhand.envs.make("residual", num_envs=2, corpus=str(corpus))
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(40,) + env.action_space.shape).astype(np.float32)
    for a in actions[:20]:
        env.step(a)
    state = env.save_state()
    first = [env.step(a)[0] for a in actions[20:]]
    env.load_state(state)
    again = [env.step(a)[0] for a in actions[20:]]
    assert all(np.array_equal(x, y) for x, y in zip(first, again))


def test_bad_inputs(corpus, tmp_path):
    env = bodyhand.envs.make("residual", num_envs=2, corpus=str(corpus))
    env.reset(seed=0)
    with pytest.raises(bodyhand.BodyhandError, match="expected"):
        env.step(np.zeros((3, env.single_action_space.shape[0])))
    with pytest.raises(bodyhand.BodyhandError):
        bodyhand.envs.make("residual", num_envs=2, corpus=str(tmp_path / "missing"))
