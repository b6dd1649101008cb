"""Warm numba's cache for every allocator kernel, the model-typed control step included.

:func:`uvms_allocator.kernels.warm_up` calls the kernels whose argument types need no
model; :func:`control_step` takes ``UvmsModel.kernel_arrays()``, so it is compiled (or
loaded) through an ``Allocator`` of a model. This module sits above both the kernels
and the core, so that neither imports the other back (``test_import_cycles``).
``make setup`` calls ``warm_up(model=UvmsModel.from_yaml(model_config_path()))``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from uvms_allocator import kernels
from uvms_allocator.config import AllocatorConfig
from uvms_allocator.core import Allocator

if TYPE_CHECKING:
    from uvms_model import UvmsModel


def warm_up(n: int = 9, p: int = 11, model: UvmsModel | None = None) -> None:
    """Compile or load every allocator kernel.

    Parameters
    ----------
    n, p : int
        Generalized coordinates and actuators of the shapes the model-free kernels are
        called with.
    model : UvmsModel, optional
        With a model, also :func:`uvms_allocator.kernels.control_step`, through an
        ``Allocator`` of it (``Allocator`` warms the step at its construction).
    """
    kernels.warm_up(n, p)
    if model is not None:
        Allocator(model, AllocatorConfig())
