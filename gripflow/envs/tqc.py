"""``gripflow train tqc``: the seed's algorithm, TQC (sb3-contrib), on the grasping environment's low-dimensional
observation, learning from a recorded dataset's steps as well as its own.

The environment is the dataset's card's (train objects), with ``obs_mode="state"`` (the jaws' 7 numbers
and 8 per object) and the action taken the step before
(:class:`~gripflow.envs.demo_tqc.PreviousAction`). With demonstrations (the default), training runs in
three phases inside one wall-clock budget of ``minutes``:

1. every recorded step (observation, action, reward, the next observation, done) goes into TQC's
   replay buffer, and the actor imitates the successful episodes' steps alone (behaviour cloning,
   :data:`PRETRAIN_SHARE` of the budget);
2. TQC's own updates run on the recorded steps alone with the actor held still, so that the critics
   learn the value of the imitating actor's choices before it is steered by them (:data:`WARM_UP_SHARE`);
3. TQC in the environment, one update per step, each followed by one imitation step
   (:class:`~gripflow.envs.demo_tqc.DemoTQC`, after Nair et al. 2018), the recorded steps staying in
   the buffer.

``--no-demos`` is TQC alone from an empty buffer (the same networks, the actor's learning rate the
critics', the entropy's weight tuned, the observation not standardised). Training stops at ``minutes`` (or ``steps``
environment steps). The run directory gets ``model.zip`` (sb3's own format, loadable with
``sb3_contrib.TQC.load``) and ``config.json``.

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
from gripflow.loaders.rl.steps import previous_actions

__all__ = ["MODEL", "TQCPolicy", "TQCTrainResult", "load_tqc", "train_from_options", "train_tqc_run"]

MODEL = "tqc"
#: the observation's keys the policy reads (the last added by :class:`~gripflow.envs.demo_tqc.PreviousAction`)
INPUTS = ("state", "objects", "prev_action")
#: shares of the budget spent imitating the demonstrations alone, then on TQC's updates from the recorded steps
#: alone, before the first environment step
PRETRAIN_SHARE = 0.25
WARM_UP_SHARE = 0.1
#: the entropy's weight when learning from demonstrations, fixed: tuned automatically, it rose to widen the
#: imitating actor's narrow spread, and the wider exploration dropped the grasps
ENT_COEF = 0.01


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
    """(obs dict, next obs dict, actions, rewards, dones, successful) of every recorded step, batched; the
    observation holds ``prev_action`` (:class:`~gripflow.envs.demo_tqc.PreviousAction`), ``successful`` marks the
    steps of episodes that lifted an object."""
    cols = read_columns(dataset, [schema.STATE, schema.ENV_STATE, schema.ACTION, schema.REWARD, schema.DONE,
                                  schema.SUCCESS, "episode_index"])
    n = len(cols["episode_index"])
    state = np.asarray(cols[schema.STATE], np.float32).reshape(n, 7)
    objects = np.asarray(cols[schema.ENV_STATE], np.float32).reshape(n, -1, 8)
    if objects.shape[1] != k:
        raise GripflowError(f"{dataset}: its steps describe {objects.shape[1]} objects and its card's environment "
                            f"{k}; label the collection again")
    ep = np.asarray(cols["episode_index"]).reshape(n)
    done = np.asarray(cols[schema.DONE]).reshape(n).astype(bool)
    actions = np.clip(np.asarray(cols[schema.ACTION], np.float32).reshape(n, 5), -1, 1)
    prev = previous_actions(actions, np.r_[True, ep[1:] != ep[:-1]])
    nxt = np.minimum(np.arange(n) + 1, n - 1)
    last = done | (ep[nxt] != ep)
    nxt = np.where(last, np.arange(n), nxt)  # a final step's next observation is never used (done masks it)
    won = np.isin(ep, np.unique(ep[np.asarray(cols[schema.SUCCESS]).reshape(n).astype(bool)]))
    obs = {"state": state, "objects": objects, "prev_action": prev}
    next_obs = {"state": state[nxt], "objects": objects[nxt], "prev_action": actions}
    return obs, next_obs, actions, np.asarray(cols[schema.REWARD], np.float32).reshape(n), last, won


def train_tqc_run(dataset, run_dir, *, minutes: float = 20.0, steps: int = 10**9, seed: int = 0, demos: bool = True,
                  overwrite: bool = False, progress=None, threads: int = 2) -> TQCTrainResult:
    """Train TQC on ``dataset``'s card's environment into ``run_dir`` (see the module's docstring)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from gripflow.envs.demo_tqc import DemoTQC, PreviousAction, Standardise, flat_observation

    run = check_run_dir(run_dir, [dataset], overwrite=overwrite)
    card = dataset_card(dataset)
    card = replace(card, grasp_objects=replace(card.grasp_objects, split="train"))
    env = PreviousAction(GraspEnv(card, split=None, obs_mode="state", rgb=False, **_env_kwargs(card)))
    torch.set_num_threads(threads)
    demo = _demo_transitions(dataset, env.unwrapped.max_objects) if demos else None
    extractor = {}
    if demo is not None:  # standardise the inputs by the recorded steps' statistics
        flat = flat_observation(demo[0])
        extractor = {"features_extractor_class": Standardise,
                     "features_extractor_kwargs": {"mean": flat.mean(0).tolist(),
                                                   "std": np.maximum(flat.std(0), 1e-3).tolist()}}
    model = DemoTQC("MultiInputPolicy", env, seed=seed, learning_starts=1000 if demo is None else 0,
                    buffer_size=300_000, batch_size=256, gamma=0.99, ent_coef=ENT_COEF if demo is not None else "auto",
                    policy_kwargs={"net_arch": {"pi": [512, 512, 512], "qf": [256, 256]}, "n_critics": 2,
                                   **extractor}, verbose=0, device="cpu")
    if demo is None:
        model.actor_lr_scale = 1.0  # TQC alone: nothing to imitate, nothing to hold the actor's step back for
    t0, budget = time.perf_counter(), minutes * 60.0
    demo_steps = imitated = 0
    if demo is not None:
        obs, next_obs, actions, rewards, dones, won = demo
        buf = model.replay_buffer
        for i in range(len(actions)):
            buf.add({k: v[i:i + 1] for k, v in obs.items()}, {k: v[i:i + 1] for k, v in next_obs.items()},
                    actions[i:i + 1], rewards[i:i + 1], dones[i:i + 1], [{}])
        demo_steps = len(actions)
        if won.any():
            model.set_demos({k: v[won] for k, v in obs.items()}, actions[won], seed=seed)
            imitated = int(won.sum())
            # the actor first imitates, then the critics learn its value on the recorded steps, then the environment
            model.pretrain(10**9, until=lambda: time.perf_counter() - t0 > PRETRAIN_SHARE * budget)
            model.warm_up(10**9, until=lambda: time.perf_counter() - t0 > (PRETRAIN_SHARE + WARM_UP_SHARE) * budget)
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

    if time.perf_counter() - t0 < budget:
        model.learn(total_timesteps=int(steps), callback=Budget(), progress_bar=False)
    env.close()
    minutes_used = (time.perf_counter() - t0) / 60.0
    run.mkdir(parents=True, exist_ok=True)
    model.save(run / "model.zip")
    cfg = {"model": MODEL, "observation": {"state": 7, "max_objects": env.unwrapped.max_objects, "object_features": 8},
           "inputs": list(INPUTS),
           "dataset": {"roots": [str(Path(dataset).resolve())], "demo_steps": demo_steps, "imitated_steps": imitated},
           "train": {"minutes": minutes_used, "env_steps": int(model.num_timesteps), "episodes": len(outcomes),
                     "seed": seed, "successes": outcomes, "updates": int(model._n_updates),
                     "imitation_steps": len(getattr(model, "bc_losses", []))}}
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
        self.prev = np.zeros(5, np.float32)

    def reset(self, env, obs) -> None:
        from gripflow.models.rl.bc import check_observation

        check_observation(self.config, env.observation_space, self.run_dir)
        self.prev = np.zeros(5, np.float32)

    def act(self, obs) -> np.ndarray:
        a, _ = self.model.predict({"state": obs["state"], "objects": obs["objects"], "prev_action": self.prev},
                                  deterministic=True)
        a = np.asarray(a, np.float32)
        self.prev = np.clip(a, -1.0, 1.0)
        return a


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
    if tuple(cfg.get("inputs", ())) != INPUTS:
        raise CheckpointError(f"{run}: a run of an older TQC (inputs {cfg.get('inputs')}); train it again")
    try:
        model = TQC.load(run / "model.zip", device="cpu")
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{run / 'model.zip'}: cannot be loaded ({exc}); train the run again") from None
    return TQCPolicy(model, cfg, str(run))
