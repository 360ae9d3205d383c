"""The CloudGripper gripper as every workcell sees it: the fingers' footprints and how they are drawn.

The gripper is a gantry head with pose (x, y, z, θ) and an opening in [0, 1] of
``gripper.max_opening_m``. Its two fingers are boxes ``finger_length_m`` along
the gripper's x axis and ``finger_width_m`` across it, on either side of the
closing axis. Pure geometry here; the fingers' collision bodies are
:class:`gripflow.collectors.cell.KinematicGripper`.
"""

from __future__ import annotations

import numpy as np

from gripflow.collectors.imaging import Renderer
from gripflow.datasets.card_specs import GripperSpec

__all__ = ["draw_fingers", "draw_fingers_px", "finger_centres_m", "finger_polygons_m"]

_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def finger_centres_m(spec: GripperSpec, x: float, y: float, theta: float, opening: float) -> np.ndarray:
    """(2, 2) plate positions of the two fingers' centres, metres (the first on the gripper's -y side)."""
    across = np.array([-np.sin(theta), np.cos(theta)])  # gripper y, the closing axis
    offset = opening * spec.max_opening_m / 2 + spec.finger_width_m / 2
    return np.array([x, y]) + np.outer([-offset, offset], across)


def finger_polygons_m(spec: GripperSpec, x: float, y: float, z: float, theta: float, opening: float) -> np.ndarray:
    """The two fingers' footprints as a (2, 4, 3) array of world corners at height ``z``.

    Examples
    --------
    >>> from gripflow.datasets import load_card
    >>> g = load_card("rope-thin").gripper
    >>> corners = finger_polygons_m(g, 0.1, 0.1, 0.0, 0.0, 0.0)
    >>> round(float(corners[1, :, 1].max() - corners[0, :, 1].min()), 4)  # closed: two finger widths
    0.012
    """
    c, s = np.cos(theta), np.sin(theta)
    along, across = np.array([c, s]), np.array([-s, c])
    centres = finger_centres_m(spec, x, y, theta, opening)
    corner = (_CORNERS[:, :1] * (spec.finger_length_m / 2) * along
              + _CORNERS[:, 1:] * (spec.finger_width_m / 2) * across)
    xy = centres[:, None, :] + corner[None, :, :]
    return np.concatenate([xy, np.full((2, 4, 1), z)], axis=2)


def draw_fingers_px(renderer: Renderer, img: np.ndarray, corners_px: np.ndarray, z: float) -> None:
    """Draw the fingers from their projected (2, 4, 2) corners; ``z`` (m) dims them when lifted."""
    dim = 1.0 - 0.5 * min(1.0, z / max(renderer.card.gripper.lift_m, 1e-9))
    colour = tuple(int(c * dim) for c in renderer.look.finger_bgr)
    renderer.fill_polygons_px(img, [corners_px[0], corners_px[1]], colour)


def draw_fingers(renderer: Renderer, img: np.ndarray, x: float, y: float, z: float, theta: float,
                 opening: float) -> None:
    """Draw the gripper's fingers at a pose (dimmer when lifted off the plate)."""
    # one projection for both; a 12 mm edge bends far less than a pixel in the lens
    corners = finger_polygons_m(renderer.card.gripper, x, y, z, theta, opening)
    draw_fingers_px(renderer, img, renderer.camera.project(corners), z)
