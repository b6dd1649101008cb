"""Quintic Hermite interpolation of (position, velocity, acceleration) samples.

The one implementation is :mod:`uvms_model.hermite` (shared with the allocator, which
samples the planner's ``JointTrajectory`` with the same polynomials); this module keeps
the planner's name for its numpy entry, :func:`quintic_hermite`, so the planner's modules
import it from their own package.
"""

from uvms_model.hermite import quintic_hermite

__all__ = ["quintic_hermite"]
