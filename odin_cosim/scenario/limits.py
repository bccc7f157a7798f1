"""Where a run stops being a motion of the vehicle: the limits of a sane state.

The master ends a run whose state leaves these bounds (a divergence, exit 1);
the scenario loader refuses a start that is already beyond them (bad input,
exit 2), so both read the same numbers from here.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DivergenceLimits", "DIVERGENCE"]


@dataclass(frozen=True)
class DivergenceLimits:
    """When a run has diverged and is ended (exit 1) instead of integrated on.

    A state beyond any of these is not a motion of the vehicle but of the
    numerics: ODIN moves at about 1 m/s and turns at well under 1 rad/s.
    """

    position_beyond_path_m: float = 1e3
    """Distance (m) beyond the bounding box of the path's waypoints and the start."""
    speed_mps: float = 50.0
    """Largest body-frame speed component |u|, |v|, |w| (m/s)."""
    angular_rate_rad_s: float = 50.0
    """Largest body angular rate |p|, |q|, |r| (rad/s)."""
    consecutive_failed_updates: int = 30
    """Control updates in a row whose solve failed (the fallback was applied)."""


DIVERGENCE = DivergenceLimits()
"""The limits :func:`run_scenario` uses by default."""
