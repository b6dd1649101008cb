"""UVMS simulator: the plant (vehicle-manipulator dynamics, actuators, sensors) and /clock."""
