"""``UvmsModel.kernel_arrays()``: the named, read-only arrays other packages' kernels take."""

import inspect

from model_support import PAPER_CONFIG
import numpy as np

from uvms_model import KernelArrays, UvmsModel
from uvms_model import kernels as k


def test_fields_are_the_kernels_arguments_in_order():
    # a package's compiled loop passes the tuple on to these kernels: order and names
    # must be their arguments' (q, w, and the per-call ones left out)
    for kernel, per_call in ((k.bias, {"q", "w", "terms"}),
                             (k.inverse_dynamics, {"q", "w", "wdot"})):
        args = [a for a in inspect.signature(kernel.py_func).parameters if a not in per_call]
        assert list(KernelArrays._fields) == args


def test_arrays_are_read_only_and_hold_the_configured_bodies():
    model = UvmsModel.from_yaml(PAPER_CONFIG)
    ka = model.kernel_arrays()
    assert isinstance(ka, KernelArrays) and isinstance(ka, tuple)
    assert all(not a.flags.writeable for a in ka)
    cfg = model.config
    masses = [cfg.vehicle.mass] + [lk.mass for lk in cfg.links]
    rigid = ka.inertia - ka.added
    np.testing.assert_allclose(rigid[:, 0, 0], masses, rtol=1e-12)
    np.testing.assert_allclose(ka.restoring[:, 0], np.array(masses) * cfg.environment.gravity,
                               rtol=1e-12)
    assert np.array_equal(ka.gravity_dir, [0.0, 0.0, 1.0])
    assert np.array_equal(ka.current, np.zeros(3))
    assert np.array_equal(ka.axes[1:], [lk.joint.axis for lk in cfg.links])
