"""UVMS controller and fault-tolerant thrust allocation (no ROS in the core).

``Allocator(model, config)`` runs the third-order model-based law of the UDMP paper
(NOTES.md item 3) with the fault-saturation allocation of Eqs. 15-23 and a
box-constrained priority layer; ``AllocatorConfig`` holds its validated parameters.
See ``docs/allocator.md``.
"""

from uvms_allocator.config import AllocatorConfig, AllocatorConfigError, hurwitz
from uvms_allocator.core import Allocator, AllocatorStatus, StateCheck, StepOutput
from uvms_allocator.trajectory import PlanSampler, TrajectoryError

__all__ = [
    "Allocator",
    "AllocatorConfig",
    "AllocatorConfigError",
    "AllocatorStatus",
    "PlanSampler",
    "StateCheck",
    "StepOutput",
    "TrajectoryError",
    "hurwitz",
]
