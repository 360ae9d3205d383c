"""Push windows: what a push model learns from and is scored on, read once from a labelled push dataset.

Two views of the same frames, both in plate metres and radians:

* **steps** (:attr:`PushData.steps`): every labelled contact frame whose next frame is
  labelled too: the contact point (from the card's nominal centre of mass) and inward
  normal in the object's frame, the fingers' velocity in that frame, the contact's
  features, the analytic model's twist (nominal parameters, point or line contact), and
  the object's observed twist to the next frame (of the nominal centre of mass, object
  frame). A one-step model is trained on these.
* **windows** (:class:`PushWindows`): from a contact frame t₀, the object's pose at t₀,
  the fingers' path over t₀..t₀+H (in t₀'s object frame) and the object's pose over
  t₀+1..t₀+H (in t₀'s object frame): what a rollout is scored on.

Each also carries its **context**: the episode's last :data:`CONTEXT` contact steps
before it (the same object, friction and centre of mass), from which a model can
tell this episode's physics, zero where the episode has fewer.

Episodes are split into train and held-out by a seeded permutation, as the rope's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripflow.datasets.push import schema
from gripflow.datasets.push.contact import block_size_m, contact_features, find_contact, pusher_polygon_m
from gripflow.datasets.push.mechanics import pushed_twist
from gripflow.datasets.push.mechanics import rotate
from gripflow.errors import DatasetError

__all__ = ["CONTACT_FEATURES", "CONTEXT", "STEP_FEATURES", "PushData", "PushDataset", "PushMeta", "PushWindows", "load_push_data", "observed_twist",
           "split_episodes"]

CONTEXT = 12  # contact steps of the episode's past a model sees
STEP_FEATURES = 9  # r (2), n (2), v (2), observed twist (3)
CONTACT_FEATURES = 3  # the block's turn (sin 4φ, cos 4φ) and the contact's distance to a corner


@dataclass(frozen=True)
class PushMeta:
    """The dataset's object and pusher, from its provenance (the card's nominal values)."""

    footprint_m: np.ndarray
    disc_radius_m: float | None
    c_m: float
    com_m: np.ndarray
    mu_pusher: float
    pusher_m: tuple[float, float]
    fps: int
    height_m: float
    order: int  # the footprint's symmetry: its turn is known modulo 2π / order (0: a disc, unobservable)
    pressure: str = "uniform"  # the support's nominal pressure: "uniform" over the footprint or "rim"

    @classmethod
    def from_card(cls, card) -> "PushMeta":
        """The card's nominal object and pusher, as a dataset's provenance records them."""
        from gripflow.datasets.geometry import symmetry_order
        from gripflow.datasets.push.card import footprint_m
        from gripflow.datasets.push.mechanics import limit_surface_c

        obj = card.push_object
        fp = footprint_m(obj)
        disc = obj.shape == "disc"
        return cls(fp, obj.radius_m if disc else None, limit_surface_c(fp, obj.com_m, pressure=obj.pressure),
                   np.asarray(obj.com_m, np.float64), obj.mu_pusher,
                   block_size_m(card.gripper), card.fps, obj.height_m,
                   0 if disc else symmetry_order(fp), obj.pressure)


@dataclass(frozen=True)
class PushData:
    """A push dataset's frames as arrays (T frames), and the steps the models learn from.

    ``card`` (T,) names each frame's card (the episode's task text); ``meta`` the card's nominals.
    """

    root: str
    episode: np.ndarray  # (T,) int
    card: np.ndarray  # (T,) str
    pose: np.ndarray  # (T, 3) labelled object pose, NaN where flagged
    pusher: np.ndarray  # (T, 3) fingers' x, y (m), θ (rad)
    velocity: np.ndarray  # (T, 2) fingers' velocity to the next frame, plate frame
    lowered: np.ndarray  # (T,) bool: the fingers can touch the object
    contact: np.ndarray  # (T, 4) contact point and normal, object frame (NaN without)
    push_index: np.ndarray  # (T,) int
    ok: np.ndarray  # (T,) bool
    meta: dict  # card name → PushMeta
    steps: dict  # "frame" (S,), "r", "n", "v" (S, 2), "g", "analytic", "twist" (S, 3), "context" (S, K, 9)

    @property
    def episodes(self) -> np.ndarray:
        return np.unique(self.episode)


def _meta(prov: dict, root: Path) -> PushMeta:
    try:
        p = prov["push"]
        return PushMeta(np.asarray(p["footprint_m"], np.float64), p.get("disc_radius_m"), float(p["limit_surface_c_m"]),
                        np.asarray(p["com_nominal_m"], np.float64), float(p["mu_pusher_nominal"]),
                        (float(p["pusher_m"]["length"]), float(p["pusher_m"]["width"])), int(p["fps"]),
                        float(p["height_m"]), int(p["symmetry_order"]), str(p.get("pressure", "uniform")))
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{root / 'meta' / 'gripflow.json'}: no usable push entry ({exc}); push models read "
                           "datasets written by `gripflow label` from push episodes") from None


def load_push_data(roots) -> PushData:
    """Read one or more push datasets (their episodes renumbered one after the other) into :class:`PushData`.

    Raises
    ------
    DatasetError
        When a dataset lacks a push feature (listing them all) or its push provenance.
    """
    from gripflow.datasets.lerobot_reader import read_columns, read_episode_table, read_info
    from gripflow.datasets.side_files import read_normaliser, read_provenance

    roots = [Path(r) for r in ([roots] if isinstance(roots, (str, Path)) else roots)]
    parts, meta, offset = [], {}, 0
    for root in roots:
        feats = read_info(root)["features"]
        missing = [k for k in schema.REQUIRED if k not in feats]
        if missing:
            raise DatasetError(f"{root}: not a push dataset: it lacks {', '.join(missing)}; push models read datasets "
                               "that `gripflow label` made from push episodes")
        prov = read_provenance(root) or {}
        norm = read_normaliser(root, prov)
        if norm is None:
            raise DatasetError(f"{root / 'meta' / 'gripflow.json'}: no normaliser entry; push models read datasets "
                               "written by `gripflow label`")
        cols = read_columns(root, [schema.STATE, schema.POSE, schema.PUSHER_VELOCITY, schema.LOWERED, schema.CONTACT,
                                   schema.PUSH_INDEX, schema.OK, "episode_index"])
        table = read_episode_table(root)
        ep = cols["episode_index"].ravel().astype(np.int64)
        cards = np.empty(len(ep), object)
        for e, row in table.items():
            tasks = row.get("tasks")
            text = tasks[0] if isinstance(tasks, list) and tasks else str(tasks or "")
            cards[ep == e] = text[text.rfind("(") + 1:text.rfind(")")] if "(" in text else text
        for card in set(cards):
            meta[card] = _meta(prov, root)
        (x0, x1), (y0, y1) = norm
        st = cols[schema.STATE].astype(np.float64)
        pusher = np.column_stack([x0 + st[:, 0] * (x1 - x0), y0 + st[:, 1] * (y1 - y0), st[:, 2] * math.pi])
        parts.append((ep + offset, cards, cols[schema.POSE].astype(np.float64), pusher,
                      cols[schema.PUSHER_VELOCITY].astype(np.float64), cols[schema.LOWERED].ravel().astype(bool),
                      cols[schema.CONTACT].astype(np.float64), cols[schema.PUSH_INDEX].ravel().astype(np.int64),
                      cols[schema.OK].ravel().astype(bool)))
        offset = int(ep.max()) + offset + 1 if len(ep) else offset
    ep, cards, pose, pusher, vel, lowered, contact, index, ok = (np.concatenate([p[i] for p in parts]) for i in range(9))
    fps = {m.fps for m in meta.values()}
    if len(fps) != 1:
        raise DatasetError(f"{', '.join(map(str, roots))}: datasets recorded at different rates ({sorted(fps)} fps)")
    steps = _steps(ep, cards, pose, pusher, vel, contact, ok, meta, fps.pop())
    return PushData(", ".join(map(str, roots)), ep, cards, pose, pusher, vel, lowered, contact, index, ok, meta, steps)


def observed_twist(pose: np.ndarray, nxt: np.ndarray, com_m: np.ndarray, fps: int) -> np.ndarray:
    """(N, 3) the object's twist from ``pose`` to ``nxt`` (N, 3): of the nominal centre of mass ((2,) or (N, 2),
    object frame), in the object's frame at ``pose``; a disc's (NaN θ) turn reads as 0."""
    theta = np.nan_to_num(pose[:, 2])
    d_origin = rotate(nxt[:, :2] - pose[:, :2], -theta) * fps
    w = np.nan_to_num(nxt[:, 2] - pose[:, 2]) * fps
    com = np.broadcast_to(np.asarray(com_m, np.float64), (len(pose), 2))
    # the centre of mass moves with the origin plus the turn about it
    v = d_origin + np.column_stack([-w * com[:, 1], w * com[:, 0]])
    return np.column_stack([v, w])


def _steps(ep, cards, pose, pusher, vel, contact, ok, meta, fps) -> dict:
    t_n = len(ep)
    nxt = np.arange(1, t_n + 1).clip(max=t_n - 1)
    usable = ok & ok[nxt] & (ep == ep[nxt]) & np.isfinite(contact).all(axis=1) & np.isfinite(vel).all(axis=1)
    usable[-1] = False
    frames = np.flatnonzero(usable)
    com = np.array([meta[c].com_m for c in cards[frames]]).reshape(-1, 2)
    r = contact[frames, :2] - com
    n = contact[frames, 2:]
    v = rotate(vel[frames], -np.nan_to_num(pose[frames, 2]))
    twist = observed_twist(pose[frames], pose[nxt[frames]], com, fps)
    g = np.zeros((len(frames), CONTACT_FEATURES))
    analytic = np.zeros((len(frames), 3))
    for card in set(cards[frames]):
        sel = np.flatnonzero(cards[frames] == card)
        m = meta[card]
        g[sel] = contact_features(m.footprint_m, contact[frames[sel], :2],
                                  pusher[frames[sel], 2] - np.nan_to_num(pose[frames[sel], 2]),
                                  disc=m.disc_radius_m is not None)
        seg = np.full((len(sel), 2, 2), np.nan)
        for j, f in enumerate(frames[sel]):  # a line contact's ends, found again from the pose and the fingers
            block = pusher_polygon_m(m.pusher_m, *pusher[f])
            found = find_contact(m.footprint_m, pose[f], block, disc_radius_m=m.disc_radius_m, segment=True)
            if found is not None and found[2] is not None:
                seg[j] = found[2] - m.com_m
        analytic[sel] = pushed_twist(r[sel], n[sel], v[sel], m.c_m, m.mu_pusher, seg).twist
    feats = np.column_stack([r, n, v, twist]) if len(frames) else np.zeros((0, STEP_FEATURES))
    context = np.zeros((len(frames), CONTEXT, STEP_FEATURES))
    for i in range(len(frames)):
        # the same episode's earlier steps (a frame's own next motion is not its context)
        j = i - 1
        k = 0
        while j >= 0 and k < CONTEXT and ep[frames[j]] == ep[frames[i]]:
            context[i, k] = feats[j]
            j -= 1
            k += 1
    return {"frame": frames, "r": r, "n": n, "v": v, "g": g, "analytic": analytic, "twist": twist,
            "context": context}


def split_episodes(episodes: np.ndarray, val_share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) episodes: a seeded permutation, at least one of each where there are two."""
    eps = np.unique(episodes)
    if len(eps) < 2:
        return eps, eps[:0]
    order = np.random.default_rng(seed).permutation(eps)
    n_val = min(max(1, round(len(eps) * val_share)), len(eps) - 1)
    return np.sort(order[n_val:]), np.sort(order[:n_val])


@dataclass(frozen=True)
class PushWindows:
    """Rollout windows of horizon H from contact frames of the given episodes.

    Attributes
    ----------
    start : (W,) int
        Each window's first frame t₀ in :class:`PushData`.
    pose0 : (W, 3)
        The object's pose at t₀ (θ NaN for a disc; its frame is then the plate's).
    pusher : (W, H + 1, 3)
        The fingers' x, y (m) and θ (rad) over t₀..t₀+H, in t₀'s object frame.
    lowered : (W, H + 1) bool
        Whether the fingers are down (can touch the object) at each of those frames.
    target : (W, H, 3)
        The object's pose over t₀+1..t₀+H in t₀'s object frame (θ NaN for a disc).
    context : (W, CONTEXT, 9)
        The episode's last contact steps before t₀.
    card : (W,) str
    """

    horizon: int
    start: np.ndarray
    pose0: np.ndarray
    pusher: np.ndarray
    target: np.ndarray
    context: np.ndarray
    card: np.ndarray
    lowered: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.start)

    @classmethod
    def from_data(cls, data: PushData, episodes, horizon: int = 10, *, cards=None) -> "PushWindows":
        """Every contact frame of ``episodes`` (of ``cards``, if given) with H labelled frames after it."""
        h = int(horizon)
        keep = np.isin(data.episode, np.asarray(episodes))
        if cards is not None:
            keep &= np.isin(data.card, list(cards))
        t_n = len(data.episode)
        starts = []
        touching = np.isfinite(data.contact).all(axis=1)
        for t in np.flatnonzero(keep & touching & data.ok):
            end = t + h
            if end < t_n and data.episode[end] == data.episode[t] and data.ok[t:end + 1].all() \
                    and np.isfinite(data.pose[t:end + 1, :2]).all():
                starts.append(t)
        start = np.asarray(starts, np.int64)
        if not len(start):
            raise DatasetError(f"{data.root}: no push window of horizon {h} in {len(np.unique(episodes))} episodes")
        span = start[:, None] + np.arange(h + 1)[None, :]
        pose0 = data.pose[start]
        theta0 = np.nan_to_num(pose0[:, 2])
        rel = data.pusher[span, :2] - pose0[:, None, :2]
        pusher_xy = np.stack([rotate(rel[w], -theta0[w]) for w in range(len(start))])
        pusher = np.concatenate([pusher_xy, (data.pusher[span, 2] - theta0[:, None])[..., None]], axis=2)
        tgt = data.pose[span[:, 1:]]
        tgt_xy = np.stack([rotate(tgt[w, :, :2] - pose0[w, :2], -theta0[w]) for w in range(len(start))])
        target = np.concatenate([tgt_xy, (tgt[..., 2] - pose0[:, None, 2])[..., None]], axis=2)
        # the context: the episode's contact steps before t₀
        sf = data.steps["frame"]
        feats = np.column_stack([data.steps[k] for k in ("r", "n", "v", "twist")]) if len(sf) else \
            np.zeros((0, STEP_FEATURES))
        context = np.zeros((len(start), CONTEXT, STEP_FEATURES))
        for w, t in enumerate(start):
            before = np.flatnonzero((sf < t) & (data.episode[sf] == data.episode[t]))[::-1][:CONTEXT]
            context[w, :len(before)] = feats[before]
        return cls(h, start, pose0, pusher, target, context, data.card[start], data.lowered[span])


class PushDataset:
    """A PyTorch map-style dataset of push windows: ``dataset[i]`` is a dict of float32 tensors.

    ``pose0`` (3,), ``pusher`` (H + 1, 3) the fingers' path and ``actions`` (H, 2) their moves (both in t₀'s
    object frame), ``target`` (H, 3) the object's poses, ``context`` (K, 9); ``__getitems__`` batches.

    Parameters
    ----------
    root : path or list of paths
        One or more push datasets from ``gripflow label``.
    horizon : int
    split : {"train", "val", "all"}
        Episodes split by a seeded permutation (``val_share``, ``seed``), or all of them.
    """

    def __init__(self, root, *, horizon: int = 10, split: str = "train", val_share: float = 0.2, seed: int = 0,
                 cards=None):
        if split not in ("train", "val", "all"):
            raise ValueError(f"split must be 'train', 'val' or 'all', got {split!r}")
        self.data = load_push_data(root)
        train, val = split_episodes(self.data.episodes, val_share, seed)
        self.episodes = {"train": train, "val": val, "all": self.data.episodes}[split]
        self.windows = PushWindows.from_data(self.data, self.episodes, horizon, cards=cards)

    def __len__(self) -> int:
        return len(self.windows)

    def __getitems__(self, idx) -> dict:
        import torch

        w = self.windows
        idx = np.asarray(idx)
        pusher = w.pusher[idx]
        out = {"pose0": w.pose0[idx], "pusher": pusher, "actions": np.diff(pusher[..., :2], axis=1),
               "target": w.target[idx], "context": w.context[idx]}
        return {k: torch.as_tensor(np.nan_to_num(v) if k != "target" else v, dtype=torch.float32)
                for k, v in out.items()}

    def __getitem__(self, i: int) -> dict:
        return {k: v[0] for k, v in self.__getitems__([i]).items()}
