"""Robust Ferrari–Canny: the grasp's quality averaged over pose and friction noise (Dex-Net 2.0).

Each of ``samples`` draws moves the grasp (σ 5 mm) and the object (σ 1 cm)
relative to each other and the friction coefficient (μ ~ N(0.5, 0.1), at least
0.05), closes the jaws again along the same axis, and scores the new contacts with
Ferrari–Canny L1; a draw where the jaws miss or no longer fit scores 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripflow.labelers.grasp.mesh import Mesh
from gripflow.labelers.grasp.quality import TORQUE_SCALING_PER_M
from gripflow.labelers.grasp.sampling import Grasp, Gripper, close_jaws_many

__all__ = ["GraspNoise", "object_scale", "robust_ferrari_canny"]


@dataclass(frozen=True)
class GraspNoise:
    """Dex-Net 2.0's uncertainty: grasp and object translation σ (m), friction mean and σ, samples."""

    grasp_sigma_m: float = 0.005
    object_sigma_m: float = 0.01
    mu_mean: float = 0.5
    mu_sigma: float = 0.1
    mu_min: float = 0.05
    samples: int = 25


def object_scale(mesh: Mesh, com_m: np.ndarray) -> float:
    """The object's size for torque scaling: its largest distance from the centre of mass (m)."""
    return float(np.max(np.linalg.norm(mesh.vertices - np.asarray(com_m), axis=1)))


def robust_ferrari_canny(mesh: Mesh, grasp: Grasp, gripper: Gripper, rng: np.random.Generator, *,
                         com_m: np.ndarray, noise: GraspNoise = GraspNoise(), soft_radius_m: float = 0.005,
                         k: int = 8, torque_scale: float = TORQUE_SCALING_PER_M) -> float:
    """Mean Ferrari–Canny L1 of ``grasp`` on ``mesh`` over ``noise.samples`` perturbed draws (>= 0).

    All draws' jaws close in one ray cast; their wrench sets are scored by the compiled two-contact
    kernel (:mod:`.wrench_kernel`), which skips the draws without force closure.
    """
    from gripflow.labelers.grasp.wrench_kernel import robust_two

    if k < 3 or soft_radius_m <= 0:
        raise ValueError(f"robust Ferrari–Canny needs soft fingers and a pyramid of 3 or more sides, got "
                         f"soft_radius_m={soft_radius_m}, k={k}")
    sigma = np.hypot(noise.grasp_sigma_m, noise.object_sigma_m)  # both are translations of one relative to the other
    mu = np.maximum(noise.mu_min, rng.normal(noise.mu_mean, noise.mu_sigma, noise.samples))
    shift = rng.normal(0.0, sigma, (noise.samples, 3))
    contacts, normals, width, ok = close_jaws_many(mesh, grasp.centre_m + shift, grasp.axis)
    ok &= (width <= gripper.usable_width_m) & (width >= gripper.min_width_m)
    return float(robust_two(contacts, normals, ok, mu, int(k), float(soft_radius_m),
                            np.asarray(com_m, dtype=np.float64), float(torque_scale)))
