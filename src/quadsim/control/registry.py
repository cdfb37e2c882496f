"""The controllers, one record each: what every other part of quadsim reads about them.

A record names a controller and says how it is configured (its declared dataclass,
whose fields are the scenario file's ``[controller.<table>]`` keys), how the compiled
loop knows it (its ``layout.CONTROLLER_*`` code; its parameters are its
configuration's kernel block, packed from ``layout.CTRL_BLOCK`` on), what it does
(follows a trajectory, flies closed-loop setpoint steps, has gains ``quadsim tune``
searches) and how the docs introduce it. The option tuples of
:mod:`quadsim.sim.options`, the scenario loader's choice of ``controller.type`` and
its "did you mean", the schema's ``[controller]`` table, the CLI's help, ``quadsim
tune``'s list and the compiled loop's "is this a tracking controller" are all read
from :func:`records`; ``tests/test_registry.py`` checks that every record is
reachable from each of them, from ``docs/control.md`` and from a test.

A user's controller is a record too, added by :func:`register` with its law (a numba
function, :mod:`quadsim.control.custom`): it flies under the code
``layout.CONTROLLER_LAW`` through a function pointer, in every loop.

How to add a controller, built in or your own: docs/architecture.md, "Adding an option".
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from quadsim._jit import layout
from quadsim._util import declare
from quadsim.control import rate_pid
from quadsim.control.config import CascadeController, GeometricController, PIDController
from quadsim.control.custom import CompiledLaw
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
        Its ``layout.CONTROLLER_*`` code, the compiled loop's switch
        (``CONTROLLER_LAW`` for every registered law).
    summary : str
        One line for the CLI's help and the docs.
    config : type or None
        Its configuration: a dataclass of declared fields
        (:class:`quadsim.control.config.Configuration`); None when it has none of its
        own (the seed's PD takes the preset's gains, open loop its ``[open_loop]`` table).
    table : str or None
        The scenario file's ``[controller.<table>]`` holding the configuration, which
        is also the ``ModelOptions`` field of a built-in one.
    tracks_trajectory : bool
        It follows a ``[trajectory]`` (the reference table), which it then needs.
    setpoint_steps : bool
        It flies the closed-loop setpoint steps of ``[setpoints]`` (z, phi, theta, psi).
    tunable : bool
        ``quadsim tune`` knows its gains (:mod:`quadsim.analysis.tuning`).
    pack : callable or None
        ``pack(config, par) -> list of float``: its kernel block from its configuration
        and the vehicle as the controller assumes it (kernel layout, its mass); None packs
        the configuration's declared fields (:func:`quadsim._util.declare.pack`).
    law : CompiledLaw or None
        The compiled law the loop calls through its function pointer (code
        ``CONTROLLER_LAW``): a registered controller's, or a built-in one's that has no
        branch of its own in the loop's switch (``rate-pid``); None for those that do.
    """

    name: str
    code: int
    summary: str
    config: type | None = None
    table: str | None = None
    tracks_trajectory: bool = False
    setpoint_steps: bool = False
    tunable: bool = False
    pack: Callable[[object, Sequence[float]], list[float]] | None = None
    law: CompiledLaw | None = None

    @property
    def block_size(self) -> int:
        """Entries of its kernel block (from layout.CTRL_BLOCK)."""
        return 0 if self.config is None else declare.block_of(self.config).size

    def packed(self, config, par: Sequence[float]) -> list[float]:
        """Its kernel block for ``config`` and the vehicle ``par`` (kernel layout)."""
        return declare.pack(config) if self.pack is None else self.pack(config, par)


def _pack_pid(config: PIDController, par: Sequence[float]) -> list[float]:
    # The altitude integral starts at the weight the controller assumes: hover.
    weight = par[layout.PAR_MASS] * par[layout.PAR_G]
    return [*config.altitude.block(integral0=weight),
            *config.roll.block(), *config.pitch.block(), *config.yaw.block()]  # fmt: skip


#: The built-in controllers, in the order of the CLI's help and the docs.
BUILT_IN = (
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
        pack=_pack_pid,
    ),
    ControllerRecord(
        name="cascade",
        code=layout.CONTROLLER_CASCADE,
        summary="cascaded position, velocity and attitude loops following a [trajectory]",
        config=CascadeController,
        table="cascade",
        tracks_trajectory=True,
    ),
    ControllerRecord(
        name="geometric",
        code=layout.CONTROLLER_GEOMETRIC,
        summary="the geometric SE(3) controller (Lee et al. 2010) following a [trajectory]",
        config=GeometricController,
        table="geometric",
        tracks_trajectory=True,
    ),
    ControllerRecord(
        name="lqr",
        code=layout.CONTROLLER_LQR,
        summary=LQR_SUMMARY,
        config=LQRController,
        table="lqr",
        setpoint_steps=True,
        pack=lambda config, par: config.block(par),
    ),
    ControllerRecord(
        name="rate-pid",
        code=layout.CONTROLLER_LAW,
        summary=rate_pid.SUMMARY,
        config=rate_pid.RatePIDController,
        table="rate-pid",
        setpoint_steps=True,
        law=CompiledLaw("rate-pid", rate_pid.rate_pid_law),
    ),
    ControllerRecord(
        name="none",
        code=layout.CONTROLLER_NONE,
        summary="open loop: U1..U4 or rotor speeds held from an [open_loop] table",
    ),
)

_RECORDS: list[ControllerRecord] = list(BUILT_IN)
_BY_NAME = {record.name: record for record in _RECORDS}
#: A controller's name: what a scenario file's ``controller.type`` and table can spell.
NAME = re.compile(r"[a-z][a-z0-9_-]{0,39}")
#: Names a registered controller may not take: the tables and keys of ``[controller]``.
RESERVED = frozenset({"type", "rate", "assumed_mass", "gains", "thrust_law", "plugin"})


def records() -> tuple[ControllerRecord, ...]:
    """Every controller: the built-in ones, then the registered ones in their order."""
    return tuple(_RECORDS)


_generation = [0]


def generation() -> int:
    """A number that changes whenever a controller is registered or removed: what the
    caches of tables derived from the registry (the schema) are keyed on."""
    return _generation[0]


def register(
    name: str, law, config: type | None = None, *, summary: str = "",
    tracks_trajectory: bool = False, replace: bool = False,
) -> ControllerRecord:  # fmt: skip
    """Add a user's controller: its law flies compiled in every loop of quadsim.

    Parameters
    ----------
    name : str
        Its ``controller.type`` (lower case letters, digits, ``-`` and ``_``; at most 40).
    law : numba function
        ``@numba.njit`` function of a :class:`quadsim.control.custom.ControlInput`
        returning ``((U1, U2, U3, U4), memory)``; compiled on first use.
    config : type, optional
        A frozen dataclass of :func:`quadsim._util.declare.param` fields, subclassing
        :class:`quadsim.control.config.Configuration`: its parameters, which the
        scenario file's ``[controller.<name>]`` sets, checked as the built-in ones'
        are; packed in declaration order from ``layout.CTRL_BLOCK`` (read their
        indices with ``declare.block_of(config).at(layout.CTRL_BLOCK)``).
    summary : str
        One line for the docs and ``--help``.
    tracks_trajectory : bool
        True: it follows a ``[trajectory]`` (``c.reference``); False: it flies
        ``[setpoints]`` (``c.setpoint``).
    replace : bool
        Replace a registered controller of that name (re-running a notebook cell).

    Returns
    -------
    ControllerRecord

    Raises
    ------
    ValueError
        For a bad name, a built-in's name, a name taken (without ``replace``), a
        configuration that is not declared or whose block does not fit the
        controller array, or a law that is not a numba function.
    """
    if not isinstance(name, str) or not NAME.fullmatch(name) or name in RESERVED:
        raise ValueError(
            f"controller name must be lower case letters, digits, '-' or '_' (at most 40, "
            f"not {', '.join(sorted(RESERVED))}), got {name!r}"
        )
    if any(r.name == name for r in BUILT_IN):
        raise ValueError(f"controller {name!r} is built in; choose another name")
    if name in _BY_NAME and not replace:
        raise ValueError(f"controller {name!r} is registered already (replace=True replaces it)")
    if config is not None:
        from quadsim.control.config import Configuration

        if not (isinstance(config, type) and issubclass(config, Configuration)
                and declare.declared(config)):  # fmt: skip
            raise ValueError(
                f"controller {name!r}: config must be a dataclass subclassing "
                "quadsim.control.config.Configuration with fields declared by "
                f"quadsim._util.declare.param, got {config!r}"
            )
        room = layout.N_CTRL - layout.CTRL_BLOCK
        if declare.block_of(config).size > room:
            raise ValueError(
                f"controller {name!r}: {declare.block_of(config).size} parameters, more than "
                f"the {room} the controller array holds"
            )
    record = ControllerRecord(
        name=name, code=layout.CONTROLLER_LAW, summary=summary or f"{name} (registered)",
        config=config, table=name if config is not None else None,
        tracks_trajectory=tracks_trajectory, setpoint_steps=not tracks_trajectory,
        law=CompiledLaw(name, law),
    )  # fmt: skip
    if name in _BY_NAME:
        _RECORDS[_RECORDS.index(_BY_NAME[name])] = record
    else:
        _RECORDS.append(record)
    _BY_NAME[name] = record
    _generation[0] += 1
    return record


def unregister(name: str) -> None:
    """Remove the registered controller ``name`` (a built-in one cannot be removed)."""
    if any(r.name == name for r in BUILT_IN) or name not in _BY_NAME:
        raise ValueError(f"no registered controller is called {name!r}")
    _RECORDS.remove(_BY_NAME.pop(name))
    _generation[0] += 1


#: The plugin files loaded, by resolved path: each runs once per process.
_PLUGINS: dict[Path, object] = {}


def unregister_all() -> None:
    """Remove every registered controller and forget the plugin files run, so that the
    next load runs them again: the clean slate of a test or a notebook. The built-in
    controllers stay."""
    for record in _RECORDS[len(BUILT_IN) :]:
        unregister(record.name)
    _PLUGINS.clear()


def load_plugin(path) -> None:
    """Run the Python file ``path`` once in this process, for the controllers it registers.

    A scenario file names it as ``[controller] plugin``; every process that loads the
    scenario (a sweep's workers too) runs it, as ``import`` would.

    Raises
    ------
    ValueError
        One line: the file is missing or not a ``.py`` file, or running it raised (the
        exception's type, message and the file's line).
    """
    path = Path(path)
    try:
        resolved = path.resolve(strict=True)
    except (OSError, RuntimeError):
        raise ValueError(f"{path}: no such file") from None
    if resolved in _PLUGINS:
        return
    if resolved.suffix != ".py" or not resolved.is_file():
        raise ValueError(f"{path}: a plugin is a Python file (.py)")
    name = "quadsim_plugin_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(name, resolved)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache and pickling find the module by name
    try:
        spec.loader.exec_module(module)
    except Exception as error:
        del sys.modules[name]
        trace = error.__traceback__
        line = None
        while trace is not None:
            if trace.tb_frame.f_code.co_filename == str(resolved):
                line = trace.tb_lineno
            trace = trace.tb_next
        where = f" (line {line})" if line else ""
        raise ValueError(
            f"{path}{where}: {type(error).__name__}: {' '.join(str(error).split())}"
        ) from None
    _PLUGINS[resolved] = module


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
            f"controller must be one of {', '.join(map(repr, names()))}; got {name!r}"
        ) from None


def names() -> tuple[str, ...]:
    """The controllers' names, in registry order."""
    return tuple(record.name for record in _RECORDS)


def tracking_names() -> tuple[str, ...]:
    """Names of the controllers that follow a trajectory."""
    return tuple(r.name for r in _RECORDS if r.tracks_trajectory)


def setpoint_names() -> tuple[str, ...]:
    """Names of the controllers that fly the closed-loop setpoint steps."""
    return tuple(r.name for r in _RECORDS if r.setpoint_steps)
