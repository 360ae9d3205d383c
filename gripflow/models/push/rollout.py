"""Rolling a push model out over a window: where the fingers touch the predicted object, and how it moves.

Every push model here is a *twist model*: given the contact point ``r`` (from the
nominal centre of mass) and inward normal ``n`` in the object's frame, the fingers'
velocity ``v`` in that frame, and the episode's context, it gives the object's twist
(of the nominal centre of mass, object frame). The rollout owns the geometry: at each
step it places the fingers' block (their known path) against the *predicted* object,
finds the contact (none: the object rests), asks the model for the twist and
integrates the pose over one frame. The analytic model, the learned one and the
hybrid differ only in their twist; the static object is the rollout that never moves.
"""

from __future__ import annotations

import numpy as np

from gripflow.datasets.push.contact import contact_features, pusher_polygon_m
from gripflow.datasets.push.contact_kernel import find_contacts
from gripflow.datasets.push.mechanics import rotate

__all__ = ["rollout", "static_rollout"]


def _step_contacts(pusher: np.ndarray, lowered, meta_of, pred: np.ndarray, k: int, rate: np.ndarray):
    """(r, n, v, g, seg) of every window at step k: the contact with the predicted object, in its frame (NaN
    where there is none), the fingers' velocity there, the contact's features and a line contact's ends.

    The windows of each card are searched at once by the compiled kernel
    (:func:`gripflow.datasets.push.contact_kernel.find_contacts`)."""
    w_n = len(pusher)
    r = np.full((w_n, 2), np.nan)
    n = np.full((w_n, 2), np.nan)
    g = np.zeros((w_n, 3))
    seg = np.full((w_n, 2, 2), np.nan)
    move = (pusher[:, k + 1, :2] - pusher[:, k, :2]) * rate[:, None]  # in t₀'s object frame
    v = rotate(move, -pred[:, 2])
    # the fingers up (lifting, travelling above the object) cannot touch it
    down = np.ones(w_n, bool) if lowered is None else lowered[:, k] & lowered[:, k + 1]
    groups: dict[int, list] = {}
    for w in np.flatnonzero(down):
        groups.setdefault(id(meta_of[w]), []).append(w)
    for rows in groups.values():
        rows = np.asarray(rows)
        meta = meta_of[rows[0]]
        px, py, pth = pusher[rows, k, 0], pusher[rows, k, 1], pusher[rows, k, 2]
        local = pusher_polygon_m(meta.pusher_m, 0.0, 0.0, 0.0)  # the block's corners about its centre
        c, s = np.cos(pth)[:, None], np.sin(pth)[:, None]
        blocks = np.stack([c * local[:, 0] - s * local[:, 1] + px[:, None],
                           s * local[:, 0] + c * local[:, 1] + py[:, None]], axis=-1)
        found, point, normal, ends = find_contacts(meta.footprint_m, pred[rows], blocks,
                                                   disc_radius_m=meta.disc_radius_m)
        pressing = found & ((normal * v[rows]).sum(axis=1) > 1e-6)
        hit = rows[pressing]
        if not len(hit):
            continue
        r[hit], n[hit] = point[pressing] - meta.com_m, normal[pressing]
        g[hit] = contact_features(meta.footprint_m, point[pressing], pth[pressing] - pred[hit, 2],
                                  disc=meta.disc_radius_m is not None)
        seg[hit] = ends[pressing] - meta.com_m  # NaN stays NaN for a point contact
    return r, n, v, g, seg


SUBSTEPS = 3  # steps per frame: the fingers move at most a few mm a frame, a third of it a step


def _refine(windows, substeps: int):
    """The fingers' path (W, H * S + 1, 3) and lowered flags with S steps per frame, linearly between frames."""
    p = windows.pusher
    f = np.arange(substeps) / substeps
    fine = (p[:, :-1, None, :] * (1 - f)[None, None, :, None] + p[:, 1:, None, :] * f[None, None, :, None])
    fine = np.concatenate([fine.reshape(len(p), -1, 3), p[:, -1:]], axis=1)
    low = windows.lowered
    if low is not None:
        both = low[:, :-1] & low[:, 1:]
        low = np.concatenate([np.repeat(both, substeps, axis=1), low[:, -1:]], axis=1)
    return fine, low


def rollout(windows, meta_by_card: dict, twist_fn, *, substeps: int = SUBSTEPS) -> np.ndarray:
    """(W, H, 3) the object's predicted poses over t₀+1..t₀+H in t₀'s object frame.

    ``twist_fn(r, n, v, g, seg, rows)`` gives the (N, 3) twists of the windows ``rows`` (indices) that touch
    the object this step; it sees their contacts (N, 2), normals (N, 2), finger velocities (N, 2), contact
    features (N, 3: :func:`~gripflow.datasets.push.contact.contact_features`) and line contacts' ends
    (N, 2, 2; NaN for a point contact), all from the nominal centre of mass. Each frame is ``substeps``
    steps (the fingers' path between frames taken as straight), so they never pass through the object.
    """
    w_n, h = len(windows), windows.horizon
    meta_of = [meta_by_card[c] for c in windows.card]
    com = np.array([m.com_m for m in meta_of]).reshape(-1, 2)
    rate = np.array([m.fps for m in meta_of], np.float64) * substeps
    pusher, lowered = _refine(windows, substeps)
    pred = np.zeros((w_n, 3))  # t₀'s object frame: the object starts at its origin, unturned
    out = np.zeros((w_n, h, 3))
    for k in range(h * substeps):
        r, n, v, g, seg = _step_contacts(pusher, lowered, meta_of, pred, k, rate)
        rows = np.flatnonzero(np.isfinite(r).all(axis=1))
        twist = np.zeros((w_n, 3))
        if len(rows):
            twist[rows] = twist_fn(r[rows], n[rows], v[rows], g[rows], seg[rows], rows)
        # the origin's velocity: the centre of mass's less the turn about it
        w = twist[:, 2]
        v_origin = twist[:, :2] - np.column_stack([-w * com[:, 1], w * com[:, 0]])
        pred = pred + np.column_stack([rotate(v_origin, pred[:, 2]), w]) / rate[:, None]
        if (k + 1) % substeps == 0:
            out[:, (k + 1) // substeps - 1] = pred
    return out


def static_rollout(windows) -> np.ndarray:
    """(W, H, 3) the object staying where it was (the do-nothing baseline)."""
    return np.zeros((len(windows), windows.horizon, 3))
