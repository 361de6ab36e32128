"""Collision detection: the state-tracking collision detection (SCD) model, Algorithm 1."""

from toolkit.collision.scd import (
    RiskRadiusConfig,
    ScdConfig,
    ScdResult,
    detect,
    detection_zones,
    line_geometry,
    repulsion_direction,
    repulsion_magnitude,
    risk_radii,
)

__all__ = [
    "RiskRadiusConfig",
    "ScdConfig",
    "ScdResult",
    "detect",
    "detection_zones",
    "line_geometry",
    "repulsion_direction",
    "repulsion_magnitude",
    "risk_radii",
]
