"""The RL task's labeller, as ``gripflow label`` sees it."""

from __future__ import annotations


from gripflow.datasets.rl import schema
from gripflow.labelers.labeller import Labeller
from gripflow.labelers.labels import EpisodeLabels
from gripflow.labelers.rl.episode import LABELLER_VERSION, label_episode

__all__ = ["RLLabeller"]


class RLLabeller(Labeller):
    """Each step of a recorded episode as a LeRobot row: observation, action, ``next.reward``, ``next.done``,
    ``next.success``."""

    kind = "rl"
    version = LABELLER_VERSION
    video = schema.VIDEO
    needs_calibration = False
    rows_name = "steps"

    def options(self, card) -> tuple:
        return (card.grasp_objects.per_scene[1],)

    def label(self, path, calibration, images=None) -> EpisodeLabels:
        return label_episode(path, images=images)

    def features(self, labelled, camera):
        k = labelled[0].arrays[schema.ENV_STATE].shape[1] // 8
        return schema.rl_features(k, camera.height_px, camera.width_px)

    def task_text(self, labels: EpisodeLabels) -> str:
        return f"grasp an object and lift it 12.5 cm ({labels.card_name})"

    def summarise(self, labelled) -> dict:
        out: dict = {}
        for lab in labelled:
            d = out.setdefault(lab.card_name, {"episodes": 0, "steps": 0, "successes": 0, "return": 0.0})
            d["episodes"] += 1
            d["steps"] += lab.frames
            d["successes"] += int(lab.arrays[schema.SUCCESS].any())
            d["return"] += float(lab.arrays[schema.REWARD].sum())
        return out

    def describe(self, details: dict) -> list[str]:
        return [f"{card}: {d['episodes']} episodes, {d['steps']} steps, {d['successes'] / max(d['episodes'], 1):.0%} "
                f"successful, mean return {d['return'] / max(d['episodes'], 1):.1f}" for card, d in details.items()]

    def provenance(self, card) -> dict:
        from gripflow.datasets.card import card_to_dict

        r = card.rl
        return {"rl": {"env": "gripflow/GraspCloudGripper-v0", "policy": r.policy, "max_steps": r.max_steps,
                       "image_px": r.image_px, "max_step_m": r.max_step_m, "max_turn_rad": r.max_turn_rad,
                       "jaw_friction": r.jaw_friction, "split": card.grasp_objects.split,
                       "rewards": dict(schema.REWARDS),
                       "card": card_to_dict(card)}}


