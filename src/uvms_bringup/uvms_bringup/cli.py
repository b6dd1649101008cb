"""The ``uvms`` command line: ``uvms --version``, ``uvms info``.

Each verb is a thin argparse shell over :mod:`uvms_bringup.api`; a verb returns ``None``
on success or an error string, which ``main`` prints and turns into exit code 1.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import sys

from uvms_bringup import api


def _info(_args: argparse.Namespace) -> str | None:
    infos = {pkg.name: pkg for pkg in api.info()}
    for pkg in infos.values():
        if pkg.prefix is None:
            print(f'{pkg.name}: NOT FOUND ({pkg.error})')
            continue
        print(f'{pkg.name}: {pkg.prefix}')
        for exe in pkg.executables:
            print(f'  executable  {exe}')
        for cfg in pkg.config_files:
            print(f'  config      {cfg}')
    model = api.model_config()
    print(f'model config: {model if model is not None else "not installed"}')
    not_found = [name for name, pkg in infos.items() if pkg.prefix is None]
    if not_found:
        return f'packages not found: {", ".join(not_found)}; source install/setup.bash'
    missing = [
        f'{pkg} {exe}'
        for pkg, exe in api.expected_executables()
        if exe not in {path.name for path in infos[pkg].executables}
    ]
    if missing:
        return f'executables not installed: {", ".join(missing)}'
    return None


VERBS: dict[str, tuple[str, Callable[[argparse.Namespace], str | None]]] = {
    'info': ('print where each UVMS package, executable and config file is installed', _info),
}


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``uvms``."""
    parser = argparse.ArgumentParser(
        prog='uvms', description='Underwater vehicle-manipulator system tools.'
    )
    parser.add_argument('--version', action='version', version=f'uvms {api.version()}')
    sub = parser.add_subparsers(dest='verb', metavar='VERB')
    for verb, (help_text, func) in VERBS.items():
        sub.add_parser(verb, help=help_text, description=help_text).set_defaults(func=func)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uvms``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    error = args.func(args)
    if error:
        print(f'uvms {args.verb}: {error}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
