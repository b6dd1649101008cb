"""UVMS simulator: the plant (vehicle-manipulator dynamics, actuators, sensors) and /clock.

The core (``SimConfig``, ``Plant``, ``CommandValidator``, ``SimLoop``, the parameter
declarations of ``uvms_sim.parameters``) imports no ROS; ``sim_node`` wraps it. See
``docs/sim.md``.
"""

from uvms_sim.config import CurrentConfig, NoiseConfig, SimConfig, SimConfigError, ThrusterConfig
from uvms_sim.loop import LoopPort, SimLoop
from uvms_sim.parameters import PARAMETERS, ParameterSpec
from uvms_sim.plant import CommandCheck, CommandValidator, Plant, plant_model, TABLEAUS

__all__ = [
    "TABLEAUS",
    "CommandCheck",
    "CommandValidator",
    "CurrentConfig",
    "LoopPort",
    "NoiseConfig",
    "PARAMETERS",
    "ParameterSpec",
    "Plant",
    "SimConfig",
    "SimConfigError",
    "SimLoop",
    "ThrusterConfig",
    "plant_model",
]
