"""The calibration task's card section: the red-cube grid."""

from __future__ import annotations

from dataclasses import dataclass

from gripflow.datasets._spec import spec_field as _f

__all__ = ["CalibrationSpec", "check_calibration_card"]


@dataclass(frozen=True, kw_only=True)
class CalibrationSpec:
    """The red-cube calibration grid."""

    grid_nx: int = _f(min=2, max=500)
    grid_ny: int = _f(min=2, max=500)
    cube_size_m: float = _f(gt=0.0, max=0.1)
    cube_color_rgb: tuple[int, int, int] = _f(len=3, min=0, max=255)
    position_noise_m: float = _f(min=0.0, max=0.01)  # gripper repeatability (std)


def check_calibration_card(card) -> list[str]:
    """Problems of a calibration card that involve more than one field."""
    ws, cal = card.workspace, card.calibration
    out = []
    for axis in ("x", "y"):
        lo, hi = getattr(ws, f"enclosure_{axis}_m")
        if hi - lo <= cal.cube_size_m + 0.006:
            out.append(f"calibration.cube_size_m: the grid needs an enclosure wider than the cube "
                       f"plus 6 mm along {axis}")
    return out
