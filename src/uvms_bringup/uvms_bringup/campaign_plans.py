"""The plans of a campaign, computed once per fault case and method, kept on disk.

:class:`PlanStore` is the :class:`uvms_bringup.params.PlanCache` the cells of a campaign
share (``OUT/plans/<code>/<key>.pickle``); :func:`code_digest` hashes the installed code
(a changed planner never reuses an old plan; :func:`uvms_bringup.campaign_spec.cell_key`
uses it too); :func:`plans_from` installs a store for this process while inside.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import functools
import os
from pathlib import Path
from typing import Any

PLANS_DIR = 'plans'


@functools.lru_cache(maxsize=8)
def code_digest(packages: tuple[str, ...] = ('uvms_model', 'uvms_planner', 'uvms_msgs_py'),
                 configs: bool = False) -> str:
    """Hash of the installed code of ``packages``.

    Default: what a plan depends on (model, planner, message conversions); ``configs``:
    their installed config files too.
    """
    import hashlib
    import importlib.util

    from uvms_msgs_py import paths

    digest = hashlib.sha256()
    for package in packages:
        spec = importlib.util.find_spec(package)
        for folder in (spec.submodule_search_locations or []) if spec else []:
            for path in sorted(Path(folder).glob('*.py')):
                digest.update(path.name.encode())
                digest.update(path.read_bytes())
        if configs:
            try:
                config_dir = paths.package_config_dir(package)
            except paths.ConfigNotFoundError:
                continue
            for path in sorted(config_dir.rglob('*')):
                if path.is_file():
                    digest.update(str(path.relative_to(config_dir)).encode())
                    digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


class PlanStore:
    """The plans of a campaign, on disk (``OUT/plans/<code>/<key>.pickle``).

    A :class:`uvms_bringup.params.PlanCache`: the cells of a campaign differ in their
    noise seed, which the plan does not depend on, so each distinct set of planner
    parameters (a fault case and a method) is planned once by whichever worker needs it
    first and read back by the others (with a remote scheduler ``OUT`` is storage every
    worker shares). Keyed by :func:`uvms_bringup.params.plan_key` below a hash of the
    installed model, planner and conversion code, so a changed planner never reuses an
    old plan. Each ``get`` unpickles a fresh copy: no run sees another's objects.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder) / code_digest()

    def get(self, key: str) -> tuple[Any, Any, Any] | None:
        import pickle

        try:
            data = (self.folder / f'{key}.pickle').read_bytes()
        except OSError:
            return None
        try:
            planned = pickle.loads(data)  # noqa: S301 - the campaign's own files
        except Exception:  # noqa: BLE001 - a torn or foreign file: plan again
            return None
        return planned if isinstance(planned, tuple) and len(planned) == 3 else None

    def put(self, key: str, planned: tuple[Any, Any, Any]) -> None:
        import pickle

        data = pickle.dumps(planned, protocol=pickle.HIGHEST_PROTOCOL)
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = self.folder / f'.{key}.{os.getpid()}.tmp'
        tmp.write_bytes(data)
        tmp.replace(self.folder / f'{key}.pickle')  # atomic: readers see all or nothing


@contextlib.contextmanager
def plans_from(folder: Path | None) -> Iterator[None]:
    """Use the :class:`PlanStore` in ``folder`` for this process's plans while inside."""
    from uvms_bringup import params as params_mod

    if folder is None:
        yield
        return
    params_mod.use_plan_cache(PlanStore(folder))
    try:
        yield
    finally:
        params_mod.use_plan_cache(None)
