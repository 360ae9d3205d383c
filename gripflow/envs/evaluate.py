"""Policies evaluated in the grasping environment: seeded episodes on held-out objects, the seed's columns.

:func:`rollouts` runs a policy for ``episodes`` seeded episodes (episode i resets with a seed drawn
from ``(seed, i)``, so every policy meets the same scenes) and reports what the seed's table
reports: the success rate, the mean reward (return), the mean episode length and the mean length of
the successful episodes. :func:`evaluate_bc` is ``gripflow eval bc``: a behaviour-cloning run beside
the scripted planner it imitates and random actions, on the held-out objects of the card its
dataset was recorded with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from gripflow.collectors.workcell import episode_rng
from gripflow.datasets.card import card_from_dict
from gripflow.datasets.lerobot_reader import DatasetError
from gripflow.envs.grasp import GraspEnv
from gripflow.envs.policies import make_policy

__all__ = ["EVAL_SEED", "PolicyScore", "RolloutEvaluation", "dataset_card", "evaluate_bc", "evaluate_tqc", "rollouts"]

EVAL_SEED = 0x5EED


@dataclass(frozen=True)
class PolicyScore:
    """One policy over seeded episodes: the seed's columns, and each episode's outcome."""

    policy: str
    episodes: int
    success_rate: float
    mean_reward: float
    mean_length: float
    mean_success_length: float
    successes: tuple[bool, ...] = field(repr=False, default=())

    def to_dict(self) -> dict:
        return {"policy": self.policy, "episodes": self.episodes, "success_rate": self.success_rate,
                "mean_reward": self.mean_reward, "mean_length": self.mean_length,
                "mean_success_length": self.mean_success_length}

    def line(self) -> str:
        return (f"{self.policy:>10s}: success {self.success_rate:6.1%}  mean reward {self.mean_reward:7.1f}  "
                f"mean length {self.mean_length:5.1f}  successful length {self.mean_success_length:5.1f}")


def rollouts(make, card, *, episodes: int = 200, seed: int = EVAL_SEED, split: str | None = "test", name: str = "",
             obs_mode: str = "state", progress=None) -> PolicyScore:
    """Run ``make(rng)`` (a policy per episode, from its generator) for ``episodes`` seeded episodes of ``card``
    (``split``: its objects' split, the held-out ``"test"`` by default; None keeps the card's)."""
    r = card.rl
    kw = {} if r is None else {"image_px": r.image_px, "max_steps": r.max_steps, "max_step_m": r.max_step_m,
                               "max_turn_rad": r.max_turn_rad, "jaw_friction": r.jaw_friction}
    env = GraspEnv(card, split=split, obs_mode=obs_mode, rgb=False, **kw)
    wins, returns, lengths = [], [], []
    try:
        for i in range(episodes):
            env_seed = int(episode_rng(seed, i, 0).integers(0, 2**31 - 1))
            policy = make(episode_rng(seed, i, 1))
            obs, info = env.reset(seed=env_seed)
            policy.reset(env, obs)
            total, steps = 0.0, 0
            while True:
                obs, reward, terminated, truncated, info = env.step(policy.act(obs))
                total += reward
                steps += 1
                if terminated or truncated:
                    break
            wins.append(bool(info["success"]))
            returns.append(total)
            lengths.append(steps)
            if progress is not None:
                progress(i + 1, episodes, float(np.mean(wins)))
    finally:
        env.close()
    w = np.array(wins, bool)
    lengths = np.array(lengths, float)
    return PolicyScore(name or "policy", episodes, float(w.mean()), float(np.mean(returns)), float(lengths.mean()),
                       float(lengths[w].mean()) if w.any() else float("nan"), tuple(wins))


@dataclass(frozen=True)
class RolloutEvaluation:
    """``gripflow eval bc``: the model and its baselines over the same seeded episodes."""

    run_dir: str
    card: str
    split: str
    model: PolicyScore
    baselines: dict

    def describe(self) -> list[str]:
        lines = [f"{self.run_dir}: {self.model.episodes} seeded episodes of {self.card} ({self.split} objects)",
                 self.model.line()]
        return lines + [b.line() for b in self.baselines.values()]

    def to_dict(self) -> dict:
        return {"run": self.run_dir, "card": self.card, "split": self.split, "model": self.model.to_dict(),
                "baselines": {k: b.to_dict() for k, b in self.baselines.items()}}

    def ratio(self, key: str = "success_rate") -> float:
        """The model's ``key`` over the best baseline's."""
        best = max(getattr(b, key) for b in self.baselines.values())
        return getattr(self.model, key) / best if best else float("inf")


def dataset_card(dataset: str | Path):
    """The RL card an RL dataset was recorded with (kept in its ``meta/gripflow.json``)."""
    path = Path(dataset) / "meta" / "gripflow.json"
    try:
        prov = json.loads(path.read_text())
        return card_from_dict(prov["rl"]["card"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f"{path}: no RL card recorded ({exc}); label the collection again with `gripflow label`") \
            from None


def _evaluate(name: str, policy, dataset, *, split: str, episodes: int, seed: int, baselines: tuple[str, ...],
              run_dir, progress=None) -> RolloutEvaluation:
    card = dataset_card(dataset)
    objects = "all" if split == "all" else "test"
    card = replace(card, grasp_objects=replace(card.grasp_objects, split=objects))
    model = rollouts(lambda rng: policy, card, episodes=episodes, seed=seed, split=None, name=name, progress=progress)
    base = {b: rollouts(lambda rng, b=b: make_policy(b, rng), card, episodes=episodes, seed=seed, split=None, name=b)
            for b in baselines}
    return RolloutEvaluation(str(run_dir), card.name, objects, model, base)


def evaluate_bc(run_dir, dataset, *, split: str = "auto", episodes: int = 200, seed: int = EVAL_SEED,
                baselines: tuple[str, ...] = ("scripted", "random"), progress=None) -> RolloutEvaluation:
    """A behaviour-cloning run over ``episodes`` seeded episodes on the held-out objects of ``dataset``'s card,
    beside ``baselines`` on the same episodes (``split`` "all" uses every object instead)."""
    from gripflow.models.rl.bc import load_policy

    return _evaluate("bc", load_policy(run_dir), dataset, split=split, episodes=episodes, seed=seed,
                     baselines=baselines, run_dir=run_dir, progress=progress)


def evaluate_tqc(run_dir, dataset, *, split: str = "auto", episodes: int = 200, seed: int = EVAL_SEED,
                 baselines: tuple[str, ...] = ("scripted", "random"), progress=None) -> RolloutEvaluation:
    """A TQC run, as :func:`evaluate_bc` evaluates a behaviour-cloning run."""
    from gripflow.envs.tqc import load_tqc

    return _evaluate("tqc", load_tqc(run_dir), dataset, split=split, episodes=episodes, seed=seed,
                     baselines=baselines, run_dir=run_dir, progress=progress)
