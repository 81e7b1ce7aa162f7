"""Can this robot climb this stairway? (§3.1: "Is this traversable?")

The robot profile (:class:`~aom_torch.config.RobotConfig`) gives the highest step, the
steepest pitch and the narrowest width the platform handles. A stairway is traversable when
its step height and pitch are at most, and its width at least, those limits; each estimate is
first moved towards the unsafe side by ``safety_sigma`` of its standard deviation.
"""

from __future__ import annotations

import math
from typing import Mapping, NamedTuple, Optional

from aom_torch.config import RobotConfig

__all__ = ["Traversability", "assess_traversability"]


class Traversability(NamedTuple):
    """The verdict and, when it is no, every limit that failed (``reason``, ``failed``)."""

    traversable: bool
    reason: str
    failed: tuple[str, ...]


def assess_traversability(parameters: Mapping[str, float], robot: RobotConfig,
                          uncertainty: Optional[Mapping[str, float]] = None) -> Traversability:
    """Compare a stairway's parameters with a robot profile.

    Args:
        parameters: ``step_height`` (m), ``pitch_deg``, ``width`` (m) as in map.json.
        robot: the limits.
        uncertainty: standard deviations of the same keys (used with ``robot.safety_sigma``).
    Returns:
        :class:`Traversability`; missing step dimensions give ``False`` with the reason
        "step dimensions not estimated yet" (for a robot it is safer to assume it cannot).

    >>> from aom_torch.config import RobotConfig
    >>> assess_traversability({"step_height": 0.22, "pitch_deg": 35.0, "width": 1.0}, RobotConfig()).reason
    'step height 0.220 m > max_step_height 0.200 m'
    """
    unc = uncertainty or {}
    k = robot.safety_sigma

    def est(key: str, sign: float) -> Optional[float]:
        v = parameters.get(key)
        if v is None or not math.isfinite(float(v)):
            return None
        s = unc.get(key, 0.0)
        s = float(s) if s is not None and math.isfinite(float(s)) else 0.0
        return float(v) + sign * k * s

    h, p, w = est("step_height", 1.0), est("pitch_deg", 1.0), est("width", -1.0)
    if h is None or p is None or w is None:
        return Traversability(False, "step dimensions not estimated yet", ("unknown",))
    fails, why = [], []
    margin = f" ({k:g} sigma)" if k else ""
    if h > robot.max_step_height:
        fails.append("max_step_height")
        why.append(f"step height {h:.3f} m > max_step_height {robot.max_step_height:.3f} m{margin}")
    if p > robot.max_pitch_deg:
        fails.append("max_pitch_deg")
        why.append(f"pitch {p:.1f} deg > max_pitch_deg {robot.max_pitch_deg:.1f} deg{margin}")
    if w < robot.min_width:
        fails.append("min_width")
        why.append(f"width {w:.3f} m < min_width {robot.min_width:.3f} m{margin}")
    return Traversability(not fails, "; ".join(why), tuple(fails))
