"""How a flight ended: :class:`Status`, one declaration of each code, name and message.

The compiled loops return a status as an integer code (``layout.STATUS_*`` are
these codes as plain ints, so the kernels' types do not change); single flights
(:attr:`quadsim.sim.result.SimulationResult.status`), batches, sweeps, the
stepper and the environments report it by its :attr:`Status.label`.
"""

from __future__ import annotations

import enum


class Status(enum.IntEnum):
    """A flight's end: its integer code (the member's value), :attr:`label` and :attr:`message`.

    Members
    -------
    SUCCESS
        Flew to its end (or, stepping, is still flying).
    NONFINITE
        The state or the control input stopped being finite.
    GIMBAL_LOCK
        The Euler-angle body reached its pitch limit near +-90 deg.
    LANDED, CRASHED
        Touched the ground descending at most ``ground.touchdown_speed``, or faster.
    INVALID
        A sweep's flight whose drawn values the scenario loader refused: never
        flown, so no kernel returns its code.
    """

    def __new__(cls, code: int, message: str):
        member = int.__new__(cls, code)
        member._value_ = code
        member.message = message
        return member

    SUCCESS = 0, "flew to its end"
    NONFINITE = 1, "the state or the control input stopped being finite"
    GIMBAL_LOCK = 2, "the Euler-angle body reached its pitch limit near +-90 deg (gimbal lock)"
    LANDED = 3, "touched the ground descending at most ground.touchdown_speed"
    CRASHED = 4, "touched the ground descending faster than ground.touchdown_speed"
    INVALID = -1, "the scenario loader refused the drawn values; not flown"

    @property
    def label(self) -> str:
        """The status as results, tables and ``run.json`` name it: ``"success"``, ..."""
        return self.name.lower()

    @classmethod
    def label_of(cls, code: int) -> str:
        """The :attr:`label` of an integer code (a kernel's, or an element of a status array)."""
        return cls(int(code)).label
