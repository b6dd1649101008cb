"""Validation of actuator commands before they reach the plant (no ROS imports)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CommandCheck:
    """Outcome of :meth:`CommandValidator.check`: the command in actuator order, or why not."""

    accepted: bool
    command: FloatArray | None
    reason: str


class CommandValidator:
    """Checks an actuator command (names and efforts) before it may reach the plant.

    A command is rejected (with a reason) when it has unknown, duplicate or missing
    actuator names, a length that does not match its names, or a non-finite effort;
    the caller then holds the last valid command. Efforts beyond the limits are not an
    error: the actuators saturate (the plant clips).
    """

    def __init__(self, actuator_names: Sequence[str]) -> None:
        self.names = tuple(actuator_names)
        self._index = {n: i for i, n in enumerate(self.names)}

    def check(self, names: Sequence[str], efforts: ArrayLike) -> CommandCheck:
        """Validate ``efforts`` (N, N m) given for actuators ``names``."""
        names = list(names)
        try:
            values = np.array(efforts, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return CommandCheck(False, None, 'efforts are not numbers')
        if len(values) != len(names):
            return CommandCheck(False, None, f'{len(values)} efforts for {len(names)} names')
        unknown = [n for n in names if n not in self._index]
        if unknown:
            return CommandCheck(False, None, f'unknown actuator(s) {", ".join(unknown)}')
        if len(set(names)) != len(names):
            return CommandCheck(False, None, 'duplicate actuator names')
        missing = [n for n in self.names if n not in names]
        if missing:
            return CommandCheck(False, None, f'missing actuator(s) {", ".join(missing)}')
        if not np.all(np.isfinite(values)):
            bad = [n for n, v in zip(names, values, strict=True) if not math.isfinite(v)]
            return CommandCheck(False, None, f'non-finite effort for {", ".join(bad)}')
        out = np.empty(len(self.names))
        for n, v in zip(names, values, strict=True):
            out[self._index[n]] = v
        return CommandCheck(True, out, 'ok')
