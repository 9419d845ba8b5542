"""The training tasks as Gymnasium vector environments.

``make("residual" | "tracker", num_envs=...)`` builds the same batched environments
``bodyhand train`` steps, from a training TOML (default ``configs/<task>.toml``, whose
``[task] corpus`` is a ``bodyhand suite build`` folder). Observations are float32
``(num_envs, obs_dim)``; the critic's observation is ``info["critic_obs"]``. Environments
reset themselves when an episode ends (Gymnasium's same-step autoreset): the observation
returned for a finished environment is its next episode's first.
"""

import numpy as np
import gymnasium as gym
from gymnasium.vector import AutoresetMode, VectorEnv

from ._bodyhand import VecEnv

__all__ = ["BodyhandVectorEnv", "make"]


class BodyhandVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, config, num_envs=None, corpus=None):
        self._env = VecEnv(str(config), num_envs, None if corpus is None else str(corpus))
        e = self._env
        self.num_envs = e.num_envs
        self.task = e.task
        obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(e.obs_dim,), dtype=np.float32)
        # Actions are normalized: command = default_action + action_scale * action.
        act_space = gym.spaces.Box(-1.0, 1.0, shape=(e.action_dim,), dtype=np.float32)
        self.single_observation_space = obs_space
        self.single_action_space = act_space
        self.observation_space = gym.vector.utils.batch_space(obs_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(act_space, self.num_envs)
        self.action_names = e.action_names
        self.dt = e.dt
        self.max_episode_steps = e.max_episode_steps
        self._next_seed = 0

    def reset(self, *, seed=None, options=None):
        # Without a seed, each reset takes the next one, so runs stay reproducible.
        if seed is None:
            seed = self._next_seed
        self._next_seed = int(seed) + 1
        random_start = bool((options or {}).get("random_episode_start", False))
        obs, critic = self._env.reset(int(seed), random_start)
        return obs, {"critic_obs": critic}

    def step(self, actions):
        obs, critic, rewards, dones, timeouts = self._env.step(np.asarray(actions, dtype=np.float32))
        terminated = dones & ~timeouts
        return obs, rewards, terminated, timeouts, {"critic_obs": critic}

    def save_state(self):
        return self._env.save_state()

    def load_state(self, state):
        self._env.load_state(state)

    def spec_json(self):
        return self._env.spec_json()


def make(task, num_envs=None, *, config=None, corpus=None):
    """The ``task`` environments ("residual" or "tracker"), ``num_envs`` copies."""
    if task not in ("residual", "tracker"):
        raise ValueError(f"task {task!r}: expected 'residual' or 'tracker'")
    env = BodyhandVectorEnv(config or f"configs/{task}.toml", num_envs, corpus)
    if env.task != task:
        raise ValueError(f"{config}: its [task] is {env.task!r}, not {task!r}")
    return env
