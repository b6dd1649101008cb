"""uvms_model: kinematics and dynamics of an underwater vehicle-manipulator system.

No ROS imports here: the planner, the allocator and the simulator build on this package,
and its tests need no ROS graph. Conventions and equations: ``docs/model.md``.
"""

from uvms_model import kernels
from uvms_model.config import config_from_dict, load_config, ModelConfig, ModelConfigError
from uvms_model.kernels import TERM_ALL, TERM_CORIOLIS, TERM_DRAG, TERM_RESTORING
from uvms_model.model import ControlTerms, EndEffectorKinematics, KernelArrays, UvmsModel

__all__ = [
    "TERM_ALL",
    "TERM_CORIOLIS",
    "TERM_DRAG",
    "TERM_RESTORING",
    "ControlTerms",
    "EndEffectorKinematics",
    "KernelArrays",
    "ModelConfig",
    "ModelConfigError",
    "UvmsModel",
    "config_from_dict",
    "kernels",
    "load_config",
]
