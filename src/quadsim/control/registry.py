"""The controllers, one record each: what every other part of quadsim reads about them.

A record names a controller and says how it is configured (its dataclass, the
:class:`~quadsim.sim.options.ModelOptions` field and the scenario file's
``[controller.<table>]`` holding it), how the compiled loop knows it (its
``layout.CONTROLLER_*`` code and its block of the layout.CTRL_* array, with the
function that packs it), what it does (follows a trajectory, flies closed-loop
setpoint steps, has gains ``quadsim tune`` searches) and how the docs introduce it.
The option tuples of :mod:`quadsim.sim.options`, the scenario loader's choice of
``controller.type`` and its "did you mean", the CLI's help, ``quadsim tune``'s
list and the compiled loop's "is this a tracking controller" are all read from
:data:`CONTROLLERS`; ``tests/test_registry.py`` checks that every record is
reachable from each of them, from ``docs/control.md`` and from a test.

Adding a controller (see ``docs/control.md``, "Adding a controller"):

1. its module in ``quadsim/control/`` with the compiled law and its configuration
   dataclass (units, defaults, checks in ``__post_init__``, a ``block`` method, a
   ``scaled(mass, inertia)`` method for vehicles of other mass and inertia);
2. a ``layout.CONTROLLER_*`` code and, if it has constants, a layout.CTRL_* block;
3. its record below;
4. its branch in :func:`quadsim.control.dispatch.feedback_control`;
5. a ``ModelOptions`` field, its ``[controller.<table>]`` keys in
   :data:`quadsim.io.schema.CONTROLLER_KEYS` and its reader in the loader's
   ``_CONTROLLER_READERS`` (a dataclass whose fields are its keys needs none of its own);
6. its tests, a section of ``docs/control.md`` and an example in ``scenarios/``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from quadsim._jit import layout
from quadsim.control.config import CascadeController, GeometricController, PIDController
from quadsim.control.lqr import SUMMARY as LQR_SUMMARY
from quadsim.control.lqr import LQRController


@dataclass(frozen=True)
class ControllerRecord:
    """One controller as the rest of quadsim sees it.

    Attributes
    ----------
    name : str
        ``controller.type`` in a scenario file, ``ModelOptions.controller``.
    code : int
        Its ``layout.CONTROLLER_*`` code, the compiled loop's switch.
    summary : str
        One line for the CLI's help and the docs.
    config : type or None
        Its configuration dataclass; None when it has none of its own (the seed's
        PD takes the preset's gains, open loop its ``[open_loop]`` table).
    table : str or None
        The ``ModelOptions`` field holding the configuration, which is also the
        scenario file's ``[controller.<table>]``.
    tracks_trajectory : bool
        It follows a ``[trajectory]`` (the reference table), which it then needs.
    setpoint_steps : bool
        It flies the closed-loop setpoint steps of ``[setpoints]`` (z, phi, theta, psi).
    tunable : bool
        ``quadsim tune`` knows its gains (:mod:`quadsim.analysis.tuning`).
    ctrl_block : tuple of int
        (start, size) of its constants in the layout.CTRL_* array; size 0 for none.
    pack : callable or None
        ``pack(config, par) -> list of float``: its block from its configuration and
        the vehicle as the controller assumes it (kernel layout, its mass).
    pack_always : bool
        Pack the block whatever controller flies (cheap blocks, packed as they
        always were); False packs it only for this controller (the LQR's gain
        needs a linearisation and a Riccati solution), zeros otherwise.
    """

    name: str
    code: int
    summary: str
    config: type | None = None
    table: str | None = None
    tracks_trajectory: bool = False
    setpoint_steps: bool = False
    tunable: bool = False
    ctrl_block: tuple[int, int] = (0, 0)
    pack: Callable[[object, Sequence[float]], list[float]] | None = None
    pack_always: bool = True


def _pack_pid(config: PIDController, par: Sequence[float]) -> list[float]:
    # The altitude integral starts at the weight the controller assumes: hover.
    weight = par[layout.PAR_MASS] * par[layout.PAR_G]
    return [
        *config.altitude.block(integral0=weight),
        *config.roll.block(), *config.pitch.block(), *config.yaw.block(),
    ]  # fmt: skip


#: Every controller, in the order of the CLI's help and the docs.
CONTROLLERS = (
    ControllerRecord(
        name="seed-pd",
        code=layout.CONTROLLER_SEED_PD,
        summary="the seed's four PD loops, eqs. (25)-(28), gains [controller.gains] (Table 2)",
        setpoint_steps=True,
        tunable=True,
    ),
    ControllerRecord(
        name="pid",
        code=layout.CONTROLLER_PID,
        summary="PID loops for altitude, roll, pitch and yaw with anti-windup, [controller.pid]",
        config=PIDController,
        table="pid",
        setpoint_steps=True,
        tunable=True,
        ctrl_block=(layout.CTRL_PID, 4 * layout.CTRL_PID_SIZE),
        pack=_pack_pid,
    ),
    ControllerRecord(
        name="cascade",
        code=layout.CONTROLLER_CASCADE,
        summary="cascaded position, velocity and attitude loops following a [trajectory]",
        config=CascadeController,
        table="cascade",
        tracks_trajectory=True,
        ctrl_block=(layout.CTRL_CASCADE, layout.CTRL_CASCADE_SIZE),
        pack=lambda config, par: config.block(),
    ),
    ControllerRecord(
        name="geometric",
        code=layout.CONTROLLER_GEOMETRIC,
        summary="the geometric SE(3) controller (Lee et al. 2010) following a [trajectory]",
        config=GeometricController,
        table="geometric",
        tracks_trajectory=True,
        ctrl_block=(layout.CTRL_GEOMETRIC, layout.CTRL_GEOMETRIC_SIZE),
        pack=lambda config, par: config.block(),
    ),
    ControllerRecord(
        name="lqr",
        code=layout.CONTROLLER_LQR,
        summary=LQR_SUMMARY,
        config=LQRController,
        table="lqr",
        setpoint_steps=True,
        ctrl_block=(layout.CTRL_LQR, layout.CTRL_LQR_SIZE),
        pack=lambda config, par: config.block(par),
        pack_always=False,
    ),
    ControllerRecord(
        name="none",
        code=layout.CONTROLLER_NONE,
        summary="open loop: U1..U4 or rotor speeds held from an [open_loop] table",
    ),
)

_BY_NAME = {record.name: record for record in CONTROLLERS}
#: The names, in registry order.
CONTROLLER_NAMES = tuple(record.name for record in CONTROLLERS)
#: Names of the controllers that follow a trajectory.
TRACKING_CONTROLLERS = tuple(r.name for r in CONTROLLERS if r.tracks_trajectory)
#: Names of the controllers that fly the closed-loop setpoint steps.
SETPOINT_CONTROLLERS = tuple(r.name for r in CONTROLLERS if r.setpoint_steps)
#: Indexed by layout.CONTROLLER_* code: whether that controller follows a trajectory.
#: A constant tuple the compiled loop reads (numba folds it), in place of a rule on codes.
TRACKS_BY_CODE = tuple(
    any(r.tracks_trajectory for r in CONTROLLERS if r.code == code)
    for code in range(max(r.code for r in CONTROLLERS) + 1)
)


def controller(name: str) -> ControllerRecord:
    """The record of controller ``name``.

    Raises
    ------
    ValueError
        If no controller has that name; the message lists them.
    """
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"controller must be one of {', '.join(map(repr, CONTROLLER_NAMES))}; got {name!r}"
        ) from None


def controller_of_code(code: int) -> ControllerRecord:
    """The record whose ``layout.CONTROLLER_*`` code is ``code``."""
    for record in CONTROLLERS:
        if record.code == code:
            return record
    raise ValueError(f"no controller has code {code!r}")
