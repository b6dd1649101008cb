"""UVMS motion planner: unified dynamics-based motion planning (UDMP) and the CMP baseline."""
