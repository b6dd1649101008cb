"""What the ``uvms`` command line does, as functions (the CLI is a thin shell over this)."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
import os
from pathlib import Path

from uvms_msgs_py import names, paths

WORKSPACE_PACKAGES: tuple[str, ...] = (
    'uvms_model',
    'uvms_planner',
    'uvms_allocator',
    'uvms_sim',
    'uvms_msgs_py',
    'uvms_bringup',
)


@dataclass(frozen=True)
class PackageInfo:
    """Where one workspace package is installed and what it installs."""

    name: str
    prefix: Path | None
    executables: tuple[Path, ...]
    config_files: tuple[Path, ...]
    error: str | None = None


def version() -> str:
    """Return the installed version of ``uvms_bringup``."""
    try:
        return metadata.version('uvms_bringup')
    except metadata.PackageNotFoundError:
        from uvms_bringup import __version__

        return __version__


def executables(prefix: Path, package: str) -> tuple[Path, ...]:
    """Return the executables of ``package`` under ``prefix/lib/<package>``, as ros2 run does.

    Same rule as ``ros2pkg.api.get_executable_paths``: every file below
    ``lib/<package>`` (hidden folders skipped) that the user may execute.
    """
    base = prefix / 'lib' / package
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in sorted(filenames):
            path = Path(dirpath) / filename
            if os.access(path, os.X_OK):
                found.append(path)
    return tuple(found)


def package_info(package: str) -> PackageInfo:
    """Resolve one package through the ament index (``AMENT_PREFIX_PATH``)."""
    try:
        prefix = paths.package_prefix(package)
        config_dir = paths.package_config_dir(package)
    except paths.ConfigNotFoundError as exc:
        return PackageInfo(package, None, (), (), str(exc))
    configs = tuple(sorted(config_dir.glob('*'))) if config_dir.is_dir() else ()
    return PackageInfo(package, prefix, executables(prefix, package), configs)


def info() -> list[PackageInfo]:
    """Return :class:`PackageInfo` of every workspace package."""
    return [package_info(p) for p in WORKSPACE_PACKAGES]


def model_config() -> Path | None:
    """Return the installed model file, or ``None`` if it is not installed."""
    try:
        return paths.model_config_path()
    except paths.ConfigNotFoundError:
        return None


def expected_executables() -> tuple[tuple[str, str], ...]:
    """Return ``(package, executable)`` of every executable the workspace installs."""
    return names.EXECUTABLES
