"""UVMS simulator: the plant (vehicle-manipulator dynamics, actuators, sensors) and /clock.

The core (``SimConfig``, ``Plant``, ``CommandValidator``) imports no ROS; ``sim_node``
wraps it. See ``docs/sim.md``.
"""

from uvms_sim.config import CurrentConfig, NoiseConfig, SimConfig, SimConfigError, ThrusterConfig
from uvms_sim.plant import CommandCheck, CommandValidator, Plant, plant_model, TABLEAUS

__all__ = [
    "TABLEAUS",
    "CommandCheck",
    "CommandValidator",
    "CurrentConfig",
    "NoiseConfig",
    "Plant",
    "SimConfig",
    "SimConfigError",
    "ThrusterConfig",
    "plant_model",
]
