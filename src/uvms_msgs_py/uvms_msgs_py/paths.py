"""Resolution of installed configuration files through the ament index.

Each package installs its files of the workspace's ``config/`` into
``<prefix>/share/<package>/config/`` (see its ``setup.py``), so a node started with
``ros2 run`` finds its defaults without the source tree. This needs
``AMENT_PREFIX_PATH`` (``source install/setup.bash``).
"""

from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import (
    get_package_prefix,
    get_package_share_directory,
    PackageNotFoundError,
)

MODEL_PACKAGE = 'uvms_model'
MODEL_CONFIG_FILE = 'uvms.yaml'


class ConfigNotFoundError(FileNotFoundError):
    """An installed config file (or its package) cannot be found."""


def package_prefix(package: str) -> Path:
    """Return the install prefix of ``package`` (as ``ros2 run`` finds it)."""
    try:
        return Path(get_package_prefix(package))
    except (PackageNotFoundError, OSError) as exc:  # OSError: AMENT_PREFIX_PATH unset
        raise ConfigNotFoundError(
            f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH); '
            'build the workspace and `source install/setup.bash`'
        ) from exc


def package_config_dir(package: str) -> Path:
    """Return ``<prefix>/share/<package>/config`` (it may not exist)."""
    try:
        return Path(get_package_share_directory(package)) / 'config'
    except (PackageNotFoundError, OSError) as exc:  # OSError: AMENT_PREFIX_PATH unset
        raise ConfigNotFoundError(
            f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH); '
            'build the workspace and `source install/setup.bash`'
        ) from exc


def package_config_path(package: str, filename: str) -> Path:
    """Return the installed path of ``config/<filename>`` of ``package``.

    Raises
    ------
    ConfigNotFoundError
        If the package is not in the ament index or did not install the file.
    """
    path = package_config_dir(package) / filename
    if not path.is_file():
        raise ConfigNotFoundError(
            f'{package} installs no config file {filename!r} (looked for {path}); '
            f'is config/{filename} in the workspace and the package rebuilt?'
        )
    return path


def model_config_path() -> Path:
    """Return the installed vehicle-manipulator model file ``uvms_model/config/uvms.yaml``."""
    return package_config_path(MODEL_PACKAGE, MODEL_CONFIG_FILE)


def model_file(value: str) -> Path:
    """Resolve a ``model_config`` parameter value: the one rule of every node and tool.

    A bare file name (``uvms.yaml``, ``uvms_lateral_arm.yaml``) is a model installed by
    ``uvms_model`` (``share/uvms_model/config``); any other value is a path that must exist
    (:func:`resolve_config`).
    """
    return resolve_config(value, MODEL_PACKAGE)


def resolve_config(value: str, package: str) -> Path:
    """Resolve a config-file parameter value.

    A bare file name (``uvms.yaml``) is looked up in ``share/<package>/config``; any
    other value (``/abs/uvms.yaml``, ``./uvms.yaml``, ``config/uvms.yaml``) is a path
    that must exist.
    """
    if not value:
        raise ConfigNotFoundError('config file name is empty')
    path = Path(value).expanduser()
    if path.name == value:
        return package_config_path(package, value)
    if not path.is_file():
        raise ConfigNotFoundError(f'config file {value!r} does not exist')
    return path
