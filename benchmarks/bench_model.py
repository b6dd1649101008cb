"""The vehicle-manipulator model on the hot path (uvms_model), paper's 9-dof system.

Per-call cost of the compiled (numba) model through its Python API, beside the naive
numpy reference (uvms_model.reference) for the same operation; the Python -> kernel call
overhead; numba start-up costs measured in a fresh interpreter; the install size of
numba + llvmlite.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

from benchtools import per_call_us  # benchmarks/benchtools.py: run.py's directory
import numpy as np

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "uvms.yaml"
DT = 1e-3  # s, the simulator's step

# Fresh interpreter: import, build, first call of each entry point (numba cache warm).
_COLD_START = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
t1 = time.perf_counter()
import uvms_model
t2 = time.perf_counter()
model = uvms_model.UvmsModel.from_yaml(sys.argv[1])
t3 = time.perf_counter()
q = np.zeros(model.dof); w = np.zeros(model.dof); f = np.zeros(model.n_actuators)
model.forward_dynamics(q, w, f)
t4 = time.perf_counter()
model.rk4_step(q, w, f, 1e-3)
model.control_terms(q, w)
model.end_effector_kinematics(q)
model.mass_matrix(q)
t5 = time.perf_counter()
print(json.dumps({"numpy": t1 - t0, "import": t2 - t1, "build": t3 - t2,
                  "first_fd": t4 - t3, "first_rest": t5 - t4}))
"""


def _dir_size_mb(path: Path) -> float:
    total = 0
    for root, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(root, name))
            except OSError:
                pass
    return total / 1e6


def _cold_start(pkg_parent: Path) -> dict[str, float]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(pkg_parent)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    samples: list[dict[str, float]] = []
    for _ in range(3):
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", _COLD_START, str(CONFIG)], env=env,
                             check=True, capture_output=True, text=True, timeout=120)
        wall = time.perf_counter() - t0
        rec = json.loads(out.stdout.strip().splitlines()[-1])
        rec["wall"] = wall
        samples.append(rec)
    return {key: float(np.median([s[key] for s in samples])) for key in samples[0]}


def run() -> list[dict[str, Any]]:
    import llvmlite
    import numba

    import uvms_model
    from uvms_model import kernels as k
    from uvms_model import UvmsModel
    from uvms_model.reference import ReferenceModel

    model = UvmsModel.from_yaml(CONFIG)
    ref = ReferenceModel(model)
    rng = np.random.default_rng(0)
    q = np.concatenate(([1.0, -2.0, 10.0, 0.1, -0.2, 0.7], [-0.4, 0.9, 0.3]))
    w = rng.uniform(-0.3, 0.3, model.dof)
    forces = rng.uniform(-100.0, 100.0, model.n_actuators)

    # warm up: JIT (or numba cache load) of every entry point, timed
    t0 = time.perf_counter()
    model.forward_dynamics(q, w, forces)
    model.rk4_step(q, w, forces, DT)
    model.control_terms(q, w)
    model.end_effector_kinematics(q, w)
    model.mass_matrix(q)
    warmup_s = time.perf_counter() - t0

    ops: list[tuple[str, str, Callable[[], Any], Callable[[], Any]]] = [
        ("forward_dynamics", "UvmsModel.forward_dynamics",
         lambda: model.forward_dynamics(q, w, forces),
         lambda: ref.forward_dynamics(q, w, forces)),
        ("rk4_step (dt = 1 ms)", "UvmsModel.rk4_step",
         lambda: model.rk4_step(q, w, forces, DT),
         lambda: ref.rk4_step(q, w, forces, DT)),
        ("control_terms (M, xi, eta, lambda_dot)", "UvmsModel.control_terms",
         lambda: model.control_terms(q, w),
         lambda: ref.control_terms(q, w)),
        ("end_effector_kinematics (pose, J, Jdot qdot)", "UvmsModel.end_effector_kinematics",
         lambda: model.end_effector_kinematics(q, w),
         lambda: (ref.end_effector_pose(q), ref.jacobian(q))),
        ("mass_matrix", "UvmsModel.mass_matrix",
         lambda: model.mass_matrix(q),
         lambda: ref.mass_matrix(q)),
    ]
    rows: list[dict[str, Any]] = []
    step_us = 0.0
    for label, api, fast, slow in ops:
        t_fast = per_call_us(fast)
        t_slow = per_call_us(slow, min_time_s=0.15)
        if label.startswith("rk4_step"):
            step_us = t_fast
        note = (f"{api}, numba; naive numpy reference {t_slow:.0f} us "
                f"({t_slow / t_fast:.0f}x slower)")
        if label.startswith("end_effector"):
            note += "; reference computes pose + J only"
        if label.startswith("control_terms"):
            note += "; goal <= 50 us"
        if label.startswith("rk4_step"):
            note += ("; compare Fossen's PythonVehicleSimulator REMUS 100: ~76 us per step "
                     "(6 dof, explicit Euler)")
        rows.append({"name": f"{label} (9 dof)", "value": t_fast,
                     "unit": "us/step" if label.startswith("rk4") else "us/call",
                     "note": note})
        rows.append({"name": f"reference: {label} (9 dof)", "value": t_slow,
                     "unit": "us/step" if label.startswith("rk4") else "us/call",
                     "note": "uvms_model.reference (pure numpy, test/benchmark oracle)"})
    rows.insert(4, {"name": "rk4_step real-time factor (dt = 1 ms)",
                    "value": DT * 1e6 / step_us, "unit": "x real time",
                    "note": "simulated time / wall time of one compiled RK4 step (4 fd calls); "
                            "goal >= 100x (<= 10 us/step)"})
    batch = 100
    t_batch = per_call_us(lambda: model.rk4_steps(q, w, forces, DT, batch)) / batch
    rows.insert(5, {"name": f"rk4_steps, {batch} steps per call (dt = 1 ms)",
                    "value": t_batch, "unit": "us/step",
                    "note": f"UvmsModel.rk4_steps, forces held over the batch: "
                            f"{DT * 1e6 / t_batch:.0f}x real time without per-call overhead"})

    # Python -> kernel call overhead
    tree, axes, inertia, restoring, drag6, strip, ee, gravity_dir, added, current = (
        model.kernel_arrays())
    act = model.actuator_matrix()
    act.setflags(write=False)  # as the model holds it (one compiled signature)
    args = (q, w, forces, tree, axes, inertia, restoring, drag6, strip, ee, gravity_dir, act,
            added, current)
    # alternate the two in rounds and take the median of the paired differences: the
    # difference (~1 us) is below the run-to-run drift of either number on a busy host
    pairs = []
    for _ in range(7):
        t_direct = per_call_us(lambda: k.forward_dynamics(*args), min_time_s=0.05)
        t_api = per_call_us(lambda: model.forward_dynamics(q, w, forces), min_time_s=0.05)
        pairs.append((t_api, t_direct))
    t_api = float(np.median([p[0] for p in pairs]))
    t_direct = float(np.median([p[1] for p in pairs]))
    t_wrap = float(np.median([p[0] - p[1] for p in pairs]))

    @numba.njit
    def _empty(a: Any, b: Any, c: Any, d: Any, e: Any, f: Any, g: Any, h: Any, i: Any,
               j: Any, l: Any, m: Any, n: Any, o: Any) -> float:  # noqa: E741
        return 0.0

    _empty(*args)
    t_dispatch = per_call_us(lambda: _empty(*args))
    rows.append({"name": "numba dispatch, empty kernel with forward_dynamics' 14 array args",
                 "value": t_dispatch, "unit": "us/call",
                 "note": "type-dispatch + argument unboxing floor of any kernel call"})
    rows.append({"name": "UvmsModel wrapper overhead (forward_dynamics)",
                 "value": t_wrap, "unit": "us/call",
                 "note": f"API {t_api:.2f} us - direct kernel call {t_direct:.2f} us "
                         "(shape checks, np.asarray); median of 7 paired rounds"})

    # start-up costs in a fresh interpreter (numba cache already warm from above)
    cold = _cold_start(Path(uvms_model.__file__).resolve().parents[1])
    rows.append({"name": "cold start: import uvms_model", "value": cold["import"] * 1e3,
                 "unit": "ms", "note": f"fresh interpreter, numba imported here; "
                                       f"numpy import alone {cold['numpy'] * 1e3:.0f} ms"})
    rows.append({"name": "cold start: UvmsModel.from_yaml", "value": cold["build"] * 1e3,
                 "unit": "ms",
                 "note": "YAML parse, validation, packing; includes numba's start-up and the "
                         "cache load of rotation_rpy (first jit call)"})
    rows.append({"name": "cold start: first forward_dynamics", "value": cold["first_fd"] * 1e3,
                 "unit": "ms", "note": "numba cache load (warm on-disk cache), not compile"})
    rows.append({"name": "cold start: first rk4/control/ee/mass calls",
                 "value": cold["first_rest"] * 1e3, "unit": "ms",
                 "note": "cache load of the remaining entry points"})
    rows.append({"name": "cold start: process total (python -c ...)", "value": cold["wall"],
                 "unit": "s", "note": "interpreter start to all five entry points ready; "
                                      "median of 3"})
    rows.append({"name": "warm-up in this process (first call of 5 entry points)",
                 "value": warmup_s, "unit": "s",
                 "note": "cache load if the numba cache is warm; tens of s if kernels.py "
                         "changed (full compile)"})

    size = _dir_size_mb(Path(numba.__file__).parent) + \
        _dir_size_mb(Path(llvmlite.__file__).parent)
    rows.append({"name": "install size numba + llvmlite", "value": size, "unit": "MB",
                 "note": f"numba {numba.__version__}, llvmlite {llvmlite.__version__} "
                         "(site-packages dirs)"})
    return rows
