"""HER with n-step returns: ``NStepHerReplayBuffer``, SB3's ``HerReplayBuffer`` whose samples
carry the discounted sum of the next ``n_steps`` rewards.

On the nominal task SB3's off-policy algorithms reach the bound only with n-step returns
(``n_steps: 16`` in configs/sac.yaml, docs/benchmark.md): a stroke lasts 24 steps of 0.02 s,
and one-step targets at gamma 0.999 carry its worth back slowly. SB3 builds its n-step
buffer in place of the one a config names, so HER's buffer has none. This one samples as
HER does (the real goal, or a goal relabelled from the episode's later achieved goals) and
then, for each transition t and its goal g, sums the rewards of t, t+1, ..., t+m-1 under g
(the stored rewards for the real goal, ``compute_reward`` for a relabelled one), m = the
smaller of ``n_steps`` and the steps left in the episode; its next observation is that of
step t+m-1 (with g), its done that step's, and its discount gamma^m (the ``discounts`` field
SB3's SAC, TD3 and TQC read). An episode that ends within the window ends the sum there,
as SB3's n-step buffer does; a relabelled goal reached within the window does not (as for
SB3's one-step HER, the episode's own ends are the ends).

In a config or an rl-zoo3 file: ``replay_buffer_class: NStepHerReplayBuffer`` with
``replay_buffer_kwargs: {n_steps: 16, gamma: <the algorithm's gamma>, ...}`` (and HER's
own keywords).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize


class NStepHerReplayBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` with n-step returns (the module's docs)."""

    def __init__(self, *args: Any, n_steps: int = 16, gamma: float = 0.99, **kwargs: Any) -> None:
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
        if isinstance(gamma, bool) or not isinstance(gamma, int | float) or not 0 < gamma <= 1:
            raise ValueError(f"gamma must be a number in (0, 1], got {gamma!r}")
        super().__init__(*args, **kwargs)
        self.n_steps, self.gamma = n_steps, float(gamma)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        """HER's sample (its share of relabelled goals, of finished episodes only), with the
        n-step discounts, which HER's own ``sample`` does not pass on."""
        is_valid = self.ep_length > 0
        if not np.any(is_valid):
            raise RuntimeError(
                "Unable to sample before the end of the first episode: learning_starts must "
                "be more than an episode's steps"
            )
        # (numpy's global state, as HER's own sample draws from it: SB3 seeds it)
        sampled = np.random.choice(np.flatnonzero(is_valid), size=batch_size, replace=True)  # noqa: NPY002
        batch_indices, env_indices = np.unravel_index(sampled, is_valid.shape)
        k = int(self.her_ratio * batch_size)
        virtual = self._get_virtual_samples(batch_indices[:k], env_indices[:k], env)
        real = self._get_real_samples(batch_indices[k:], env_indices[k:], env)
        parts = (real, virtual)  # (HER's order)

        def cat(field: str) -> Any:
            first = getattr(real, field)
            if isinstance(first, dict):
                return {key: th.cat([getattr(d, field)[key] for d in parts]) for key in first}
            return th.cat([getattr(d, field) for d in parts])

        return DictReplayBufferSamples(
            observations=cat("observations"),
            actions=cat("actions"),
            next_observations=cat("next_observations"),
            dones=cat("dones"),
            rewards=cat("rewards"),
            discounts=cat("discounts"),
        )

    def _get_real_samples(
        self,
        batch_indices: np.ndarray,
        env_indices: np.ndarray,
        env: VecNormalize | None = None,
    ) -> DictReplayBufferSamples:
        goals = self.observations["desired_goal"][batch_indices, env_indices]
        return self.n_step_samples(batch_indices, env_indices, goals, False, env)

    def _get_virtual_samples(
        self,
        batch_indices: np.ndarray,
        env_indices: np.ndarray,
        env: VecNormalize | None = None,
    ) -> DictReplayBufferSamples:
        goals = self._sample_goals(batch_indices, env_indices)
        return self.n_step_samples(batch_indices, env_indices, goals, True, env)

    def n_step_samples(
        self,
        batch_indices: np.ndarray,
        env_indices: np.ndarray,
        goals: np.ndarray,
        relabelled: bool,
        env: VecNormalize | None = None,
    ) -> DictReplayBufferSamples:
        """The n-step samples of the transitions at (``batch_indices``, ``env_indices``) of
        finished episodes, under ``goals`` (their own with ``relabelled`` False: the stored
        rewards; else ``compute_reward``'s)."""
        size, n = self.buffer_size, self.n_steps
        start = self.ep_start[batch_indices, env_indices]
        left = self.ep_length[batch_indices, env_indices] - (batch_indices - start) % size
        m = np.minimum(n, left)  # the steps of each window (>= 1)
        steps = (batch_indices[:, None] + np.arange(n)[None, :]) % size  # (B, n)
        inside = np.arange(n)[None, :] < m[:, None]
        envs = np.broadcast_to(env_indices[:, None], steps.shape)
        if relabelled:
            rows, cols = steps[inside], envs[inside]
            if self.copy_info_dict:  # (the stored dicts themselves, n times HER's count:
                # not deep copies, as HER makes; the goal env's compute_reward only reads them)
                infos = list(self.infos[rows, cols])
            else:
                infos = [{} for _ in range(len(rows))]
            assert self.env is not None, "the buffer computes relabelled rewards with its env"
            (flat,) = self.env.env_method(
                "compute_reward",
                self.next_observations["achieved_goal"][rows, cols],
                np.repeat(goals, m, axis=0),
                infos,
                indices=[0],
            )
            rewards = np.zeros(steps.shape, dtype=np.float64)
            rewards[inside] = np.asarray(flat, dtype=np.float32)  # (the buffer's own dtype)
        else:
            rewards = np.where(inside, self.rewards[steps, envs], 0.0).astype(np.float64)
        returns = (rewards * self.gamma ** np.arange(n)[None, :]).sum(axis=1)
        last = steps[np.arange(len(m)), m - 1]
        obs = {k: v[batch_indices, env_indices] for k, v in self.observations.items()}
        next_obs = {k: v[last, env_indices] for k, v in self.next_observations.items()}
        obs["desired_goal"], next_obs["desired_goal"] = goals, goals
        done = self.dones[last, env_indices] * (1 - self.timeouts[last, env_indices])
        obs_, next_obs_ = self._normalize_obs(obs, env), self._normalize_obs(next_obs, env)
        assert isinstance(obs_, dict) and isinstance(next_obs_, dict)
        reward = self._normalize_reward(returns.astype(np.float32).reshape(-1, 1), env)
        return DictReplayBufferSamples(
            observations={k: self.to_torch(v) for k, v in obs_.items()},
            actions=self.to_torch(self.actions[batch_indices, env_indices]),
            next_observations={k: self.to_torch(v) for k, v in next_obs_.items()},
            dones=self.to_torch(done).reshape(-1, 1),
            rewards=self.to_torch(reward),
            discounts=self.to_torch((self.gamma**m).astype(np.float32)).reshape(-1, 1),
        )
