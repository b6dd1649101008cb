"""UVMS motion planner: unified dynamics-based motion planning (UDMP) and the CMP baseline.

No ROS imports here (only the ``*_node`` modules touch ROS). Usage::

    config = PlannerConfig.from_yaml("config/planner.yaml")
    p = plan(model, config)          # q0 defaults to config.initial_q
    times, q, qd, qdd = p.trajectory_points()
"""

from uvms_planner.bands import BandSplit, derive_bands
from uvms_planner.config import PlannerConfig, PlannerConfigError, Subsystem
from uvms_planner.feasibility import FeasibilityReport
from uvms_planner.hermite import quintic_hermite
from uvms_planner.paths import FourierPath
from uvms_planner.planner import (
    Plan,
    plan,
    plan_once,
    plan_when_ready,
    PlanningError,
    RealizabilityReport,
    restamp,
    TimeScalingReport,
    warm_up,
)

__all__ = [
    "BandSplit",
    "FeasibilityReport",
    "FourierPath",
    "Plan",
    "PlannerConfig",
    "PlannerConfigError",
    "PlanningError",
    "RealizabilityReport",
    "Subsystem",
    "TimeScalingReport",
    "derive_bands",
    "plan",
    "plan_once",
    "plan_when_ready",
    "quintic_hermite",
    "restamp",
    "warm_up",
]
