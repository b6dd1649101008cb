"""A folder of finished plans, keyed by what a plan depends on (one plan per run).

``uvms run`` plans each method before any node starts (the period search, the run's
end); planner_node would then plan the same again. The harness stores its plan here
and names the folder in planner_node's read-only ``plan_cache_dir`` parameter; the node
takes the stored plan when the key of its own configuration matches, else it plans.

The key is a SHA-256 over the planner configuration as the node validated it
(:meth:`PlannerConfig.to_parameters`, which holds ``initial_q``, ``start_time`` and
``initial_state_source``) and the model file's bytes. The planner is deterministic, so
a stored plan is the plan the key gives (and the graph publishes the plan the
in-process twin uses, bit for bit). Only plans from the configured ``initial_q`` at a
fixed ``start_time >= 0`` are cached: a measured initial state or ``start_time: -1``
depend on the run.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
import pickle

from uvms_planner.config import PlannerConfig
from uvms_planner.planner import Plan

SUFFIX = ".plan.pickle"


def cacheable(config: PlannerConfig) -> bool:
    """Whether a plan of ``config`` depends on nothing but the key (configured q0, fixed start)."""
    return config.initial_state_source == "configured" and config.start_time >= 0.0


def plan_key(config: PlannerConfig, model_bytes: bytes) -> str:
    """SHA-256 (hex) of the planner configuration and the model file's content."""
    text = json.dumps(config.to_parameters(), sort_keys=True, default=str)
    digest = hashlib.sha256(text.encode())
    digest.update(b"\0model\0")
    digest.update(model_bytes)
    return digest.hexdigest()


def store(folder: Path | str, key: str, plan: Plan) -> Path:
    """Write ``plan`` under ``key`` (atomically: a reader sees all of it or nothing)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{key}{SUFFIX}"
    tmp = folder / f".{key}.{os.getpid()}.tmp"
    tmp.write_bytes(pickle.dumps(plan, protocol=pickle.HIGHEST_PROTOCOL))
    tmp.replace(path)
    return path


def load(folder: Path | str, key: str) -> Plan | None:
    """Return the plan stored under ``key`` in ``folder``; None if there is none (or unreadable).

    The folder is the run's own (written by the harness of the same installation).
    """
    try:
        data = (Path(folder) / f"{key}{SUFFIX}").read_bytes()
    except OSError:
        return None
    try:
        plan = pickle.loads(data)  # noqa: S301 - the run's own file
    except Exception:  # noqa: BLE001 - a torn or foreign file: plan again
        return None
    return plan if isinstance(plan, Plan) else None
