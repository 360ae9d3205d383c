"""TQC that learns from demonstrations as well as from its own steps, and the observation it sees.

:class:`DemoTQC` is sb3-contrib's TQC with one addition, after Nair et al. (2018, "Overcoming exploration
in reinforcement learning with demonstrations"): after each TQC update, the actor takes one more step
towards a batch of the recorded successful steps' actions (behaviour cloning: the squashed mean by
squared error, the spread by likelihood), with its own Adam optimiser, so that neither loss's scale
drowns the other's. :meth:`DemoTQC.pretrain` runs those steps alone before the
first environment step, and :meth:`DemoTQC.warm_up` runs TQC's own updates on the recorded steps
before the first environment step, the actor held still (the critics learn the value of the imitating
actor's choices before it is steered by them). Saved runs are TQC runs: ``sb3_contrib.TQC.load`` reads
them where gripflow is importable (the policy's features extractor, :class:`Standardise`, is gripflow's).

:class:`PreviousAction` adds the action taken the step before to the observation (``prev_action``, zeros
after a reset): the jaws' state cannot tell "still closing" from "ready to lift", as behaviour cloning
found (:mod:`gripflow.models.rl.bc`).

This module imports torch and sb3-contrib; :mod:`gripflow.envs.tqc` imports it when it trains.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import TQC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["ACTION_CLIP", "DemoTQC", "PreviousAction", "Standardise", "flat_observation"]

#: recorded actions are clipped to this before they are imitated: the scripted policy's saturated
#: moves (exactly ±1) have an infinite pre-squash value
ACTION_CLIP = 0.97
#: the actor's TQC step's learning rate as a share of the critics'
ACTOR_LR_SCALE = 0.3
#: the spread's likelihood term against the mean's squared error in the imitation loss
SPREAD_WEIGHT = 0.01


class PreviousAction(gym.ObservationWrapper):
    """A dict observation plus ``prev_action`` (5,) float32: the last action taken (clipped to the box), zeros
    after a reset."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = spaces.Dict({**env.observation_space.spaces,
                                              "prev_action": spaces.Box(-1.0, 1.0, (5,), np.float32)})
        self._prev = np.zeros(5, np.float32)

    def reset(self, **kwargs):
        self._prev = np.zeros(5, np.float32)
        return super().reset(**kwargs)

    def step(self, action):
        out = self.env.step(action)
        self._prev = np.clip(np.asarray(action, np.float32).reshape(5), -1.0, 1.0)
        return (self.observation(out[0]), *out[1:])

    def observation(self, observation):
        return {**observation, "prev_action": self._prev.copy()}


def flat_observation(obs: dict) -> np.ndarray:
    """(N, D) float32: a batch of dict observations' arrays flattened and joined in their keys' sorted order, as
    :class:`Standardise` joins them."""
    n = len(next(iter(obs.values())))
    return np.concatenate([np.asarray(obs[k], np.float32).reshape(n, -1) for k in sorted(obs)], axis=1)


class Standardise(BaseFeaturesExtractor):
    """The dict observation flattened (keys in sorted order) and standardised by a fixed mean and spread.

    The observation is in metres, and what matters is millimetres: without standardising, the networks
    see inputs that hardly vary (behaviour cloning standardises the same way). ``mean`` and ``std`` are
    the demonstrations' (a list of D floats each); they are kept as buffers, so a saved run carries them.
    """

    def __init__(self, observation_space: spaces.Dict, mean, std):
        dim = sum(int(np.prod(s.shape)) for s in observation_space.spaces.values())
        super().__init__(observation_space, features_dim=dim)
        if len(mean) != dim or len(std) != dim:
            raise ValueError(f"mean and std need {dim} numbers each, got {len(mean)} and {len(std)}")
        self.keys = sorted(observation_space.spaces)
        self.register_buffer("mean", th.as_tensor(mean, dtype=th.float32))
        self.register_buffer("std", th.as_tensor(std, dtype=th.float32))

    def forward(self, observations: dict) -> th.Tensor:
        x = th.cat([observations[k].flatten(1) for k in self.keys], dim=1)
        return (x - self.mean) / self.std


class DemoTQC(TQC):
    """TQC whose actor also imitates recorded successful steps (see the module's docstring)."""

    #: the actor's TQC learning rate as a share of the critics' (its imitation steps keep their own)
    actor_lr_scale = ACTOR_LR_SCALE

    def set_demos(self, obs: dict[str, np.ndarray], actions: np.ndarray, *, batch_size: int = 256,
                  lr: float = 1e-3, seed: int = 0) -> None:
        """The steps to imitate: ``obs`` a dict of (N, ...) arrays keyed as the observation space, ``actions``
        (N, 5) in [-1, 1]."""
        self._demo_obs = {k: th.as_tensor(np.asarray(v, np.float32)) for k, v in obs.items()}
        self._demo_actions = th.as_tensor(np.clip(np.asarray(actions, np.float32), -ACTION_CLIP, ACTION_CLIP))
        self._demo_batch = int(batch_size)
        self._demo_gen = th.Generator().manual_seed(seed)
        self._bc_opt = th.optim.Adam(self.actor.parameters(), lr=lr)
        self.bc_losses: list[float] = []

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_demo_obs", "_demo_actions", "_demo_gen", "_bc_opt",
                "bc_losses", "actor_lr_scale"]

    def bc_step(self) -> float:
        """One actor step towards a batch of the demonstrations' actions; its loss.

        The squashed mean is fitted by squared error (as :mod:`gripflow.models.rl.bc` fits its network: a
        maximum-likelihood fit through the squashing learnt the moves far more slowly), and the spread by
        the Gaussian likelihood of the recorded actions' pre-squash values around the detached mean, so
        that the exploration noise starts as wide as the imitation's own error.
        """
        n = len(self._demo_actions)
        idx = th.randint(n, (min(self._demo_batch, n),), generator=self._demo_gen)
        obs = {k: v[idx] for k, v in self._demo_obs.items()}
        target = self._demo_actions[idx]
        mean, log_std, _ = self.actor.get_action_dist_params(obs)
        fit = ((th.tanh(mean) - target) ** 2).sum(dim=1).mean()
        residual = (th.atanh(target) - mean.detach()) / log_std.exp()
        spread = (0.5 * residual ** 2 + log_std).sum(dim=1).mean()
        loss = fit + SPREAD_WEIGHT * spread
        self._bc_opt.zero_grad()
        loss.backward()
        self._bc_opt.step()
        return float(fit.detach())

    def pretrain(self, steps: int, *, until=None) -> None:
        """``steps`` imitation steps before any environment step (or until ``until()`` is true)."""
        self.policy.set_training_mode(True)
        for _ in range(steps):
            self.bc_losses.append(self.bc_step())
            if until is not None and until():
                break

    def warm_up(self, steps: int, *, until=None, chunk: int = 10) -> None:
        """``steps`` of TQC's updates on what the replay buffer holds now, before any environment step (or until
        ``until()`` is true), with the actor held still: the critics learn the imitating actor's returns
        before it is steered by them (steered by an untrained critic, the imitation was lost)."""
        if getattr(self, "_logger", None) is None:
            self.set_logger(configure(None, []))
        scale, self.actor_lr_scale = self.actor_lr_scale, 0.0
        done = 0
        try:
            while done < steps:
                k = min(chunk, steps - done)
                super().train(gradient_steps=k, batch_size=self.batch_size)
                done += k
                if until is not None and until():
                    break
        finally:
            self.actor_lr_scale = scale
            # the held steps' Adam moments hold the untrained critics' gradients: the actor starts afresh
            self.actor.optimizer.state.clear()

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        for group in self.actor.optimizer.param_groups:  # the actor's TQC step, against its imitation step's
            group["lr"] *= self.actor_lr_scale

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        super().train(gradient_steps, batch_size)
        if getattr(self, "_demo_obs", None) is not None:
            for _ in range(gradient_steps):
                self.bc_losses.append(self.bc_step())
