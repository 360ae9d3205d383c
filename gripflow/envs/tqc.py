"""``gripflow train tqc``: the seed's algorithm, TQC (sb3-contrib), on the grasping environment's low-dimensional
observation, its replay buffer seeded with a recorded dataset's steps.

The environment is the dataset's card's (train objects), with ``obs_mode="state"``: the jaws' 7 numbers
and 8 per object. Before the first update, every step of the dataset (observation, action, reward,
the next step's observation, done) goes into TQC's replay buffer, so the recorded demonstrations
are learnt from as off-policy experience; ``--no-demos`` starts from an empty buffer. Training runs
for ``minutes`` of wall time (or ``steps`` environment steps). The run directory gets ``model.zip``
(sb3's own format, loadable with ``sb3_contrib.TQC.load``) and ``config.json``.

The training code lives beside the environment it steps, above the models (it needs both).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gripflow.datasets.lerobot_reader import read_columns
from gripflow.datasets.outputs import check_run_dir
from gripflow.datasets.rl import schema
from gripflow.errors import CheckpointError, GripflowError
from gripflow.envs.evaluate import dataset_card
from gripflow.envs.grasp import GraspEnv

__all__ = ["MODEL", "TQCPolicy", "TQCTrainResult", "load_tqc", "train_from_options", "train_tqc_run"]

MODEL = "tqc"


@dataclass(frozen=True)
class TQCTrainResult:
    run_dir: str
    env_steps: int
    demo_steps: int
    minutes: float
    episodes: int
    train_success: float

    def describe(self) -> list[str]:
        return [f"{self.run_dir}: TQC, {self.env_steps} environment steps ({self.episodes} episodes, the last 50 "
                f"lifting {self.train_success:.0%}) in {self.minutes:.1f} min, its buffer seeded with "
                f"{self.demo_steps} recorded steps"]


def _env_kwargs(card) -> dict:
    r = card.rl
    return {"image_px": r.image_px, "max_steps": r.max_steps, "max_step_m": r.max_step_m,
            "max_turn_rad": r.max_turn_rad, "jaw_friction": r.jaw_friction}


def _demo_transitions(dataset, k: int):
    """(obs dict, next obs dict, actions, rewards, dones) of every recorded step, batched."""
    cols = read_columns(dataset, [schema.STATE, schema.ENV_STATE, schema.ACTION, schema.REWARD, schema.DONE,
                                  "episode_index"])
    n = len(cols["episode_index"])
    state = np.asarray(cols[schema.STATE], np.float32).reshape(n, 7)
    objects = np.asarray(cols[schema.ENV_STATE], np.float32).reshape(n, -1, 8)
    if objects.shape[1] != k:
        raise GripflowError(f"{dataset}: its steps describe {objects.shape[1]} objects and its card's environment "
                            f"{k}; label the collection again")
    ep = np.asarray(cols["episode_index"]).reshape(n)
    done = np.asarray(cols[schema.DONE]).reshape(n).astype(bool)
    nxt = np.minimum(np.arange(n) + 1, n - 1)
    last = done | (ep[nxt] != ep)
    nxt = np.where(last, np.arange(n), nxt)  # a final step's next observation is never used (done masks it)
    obs = {"state": state, "objects": objects}
    next_obs = {"state": state[nxt], "objects": objects[nxt]}
    return obs, next_obs, np.clip(np.asarray(cols[schema.ACTION], np.float32).reshape(n, 5), -1, 1), \
        np.asarray(cols[schema.REWARD], np.float32).reshape(n), last


def train_tqc_run(dataset, run_dir, *, minutes: float = 20.0, steps: int = 10**9, seed: int = 0, demos: bool = True,
                  overwrite: bool = False, progress=None, threads: int = 2) -> TQCTrainResult:
    """Train TQC on ``dataset``'s card's environment into ``run_dir`` (see the module's docstring)."""
    import torch
    from sb3_contrib import TQC
    from stable_baselines3.common.callbacks import BaseCallback

    run = check_run_dir(run_dir, [dataset], overwrite=overwrite)
    card = dataset_card(dataset)
    card = replace(card, grasp_objects=replace(card.grasp_objects, split="train"))
    env = GraspEnv(card, split=None, obs_mode="state", rgb=False, **_env_kwargs(card))
    torch.set_num_threads(threads)
    model = TQC("MultiInputPolicy", env, seed=seed, learning_starts=1000 if not demos else 0, buffer_size=300_000,
                batch_size=256, gamma=0.99, policy_kwargs={"net_arch": [256, 256], "n_critics": 2}, verbose=0,
                device="cpu")
    demo_steps = 0
    if demos:
        obs, next_obs, actions, rewards, dones = _demo_transitions(dataset, env.max_objects)
        buf = model.replay_buffer
        for i in range(len(actions)):
            buf.add({k: v[i:i + 1] for k, v in obs.items()}, {k: v[i:i + 1] for k, v in next_obs.items()},
                    actions[i:i + 1], rewards[i:i + 1], dones[i:i + 1], [{}])
        demo_steps = len(actions)
    t0, budget = time.perf_counter(), minutes * 60.0
    outcomes: list[bool] = []

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done:
                    outcomes.append(bool(info.get("success", False)))
            elapsed = time.perf_counter() - t0
            if progress is not None and self.num_timesteps % 500 == 0:
                progress(len(outcomes), self.num_timesteps, float(np.mean(outcomes[-50:])) if outcomes else 0.0,
                         elapsed, budget)
            return elapsed < budget

    model.learn(total_timesteps=int(steps), callback=Budget(), progress_bar=False)
    env.close()
    minutes_used = (time.perf_counter() - t0) / 60.0
    run.mkdir(parents=True, exist_ok=True)
    model.save(run / "model.zip")
    cfg = {"model": MODEL, "observation": {"state": 7, "max_objects": env.max_objects, "object_features": 8},
           "dataset": {"roots": [str(Path(dataset).resolve())], "demo_steps": demo_steps},
           "train": {"minutes": minutes_used, "env_steps": int(model.num_timesteps), "episodes": len(outcomes),
                     "seed": seed, "successes": outcomes}}
    (run / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    return TQCTrainResult(str(run), int(model.num_timesteps), demo_steps, minutes_used, len(outcomes),
                          float(np.mean(outcomes[-50:])) if outcomes else 0.0)


def train_from_options(dataset, run_dir, options: dict, *, overwrite: bool = False, progress=None):
    """:func:`train_tqc_run` from the command line's options."""
    return train_tqc_run(dataset, run_dir, minutes=options.get("minutes", 20.0), seed=options.get("seed", 0),
                         demos=not options.get("no_demos", False), overwrite=overwrite,
                         progress=None if progress is None else lambda e, s, w, t, b: progress(e, s, 1 - w, t, b))


class TQCPolicy:
    """A trained TQC run as a policy (deterministic actions)."""

    name = "tqc"

    def __init__(self, model, config: dict, run_dir: str):
        self.model, self.config, self.run_dir = model, config, run_dir

    def reset(self, env, obs) -> None:
        from gripflow.models.rl.bc import check_observation

        check_observation(self.config, env.observation_space, self.run_dir)

    def act(self, obs) -> np.ndarray:
        a, _ = self.model.predict({"state": obs["state"], "objects": obs["objects"]}, deterministic=True)
        return np.asarray(a, np.float32)


def load_tqc(run_dir) -> TQCPolicy:
    """The policy a `gripflow train tqc` run holds.

    Raises
    ------
    CheckpointError
        When ``run_dir`` is not a TQC run, or its files are unreadable.
    """
    from sb3_contrib import TQC

    from gripflow.models.rl.bc import read_run_config

    run = Path(run_dir)
    cfg = read_run_config(run, MODEL)
    try:
        model = TQC.load(run / "model.zip", device="cpu")
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{run / 'model.zip'}: cannot be loaded ({exc}); train the run again") from None
    return TQCPolicy(model, cfg, str(run))
