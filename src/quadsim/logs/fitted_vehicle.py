"""``quadsim identify``: a vehicle file fitted to a flight log, validated on its held-out part.

:func:`identify_log` reads the log (an imported run folder, or a ULog imported on the way),
fits the base vehicle to it (:func:`quadsim.logs.identify.identify`), writes the fitted
vehicle as a file of the library's format (:func:`fitted_vehicle`: each fitted value cites the
log and says how it was found; each value the log does not determine keeps the base's entry
and says why), and replays the model on the held-out part of the flight with the base vehicle
and with the fitted one (:func:`quadsim.logs.model_replay.replay_model`): the prediction error
by horizon before and after.
"""

from __future__ import annotations

import dataclasses
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

from quadsim._util.files import atomic_open
from quadsim.logs.actuation import Actuation
from quadsim.logs.identify import Identification, identify
from quadsim.logs.logged_flight import LoggedFlight, px4_quad_x, read_logged_flight
from quadsim.logs.model_replay import ReplayErrors, replay_model
from quadsim.physics.vehicles import (
    Value,
    Vehicle,
    parse_vehicle,
    read_vehicle_file,
    vehicle,
    vehicle_toml,
)

#: The first line of every vehicle file ``quadsim identify`` writes: it replaces only those.
HEADER = "Written by quadsim identify"


@dataclass(frozen=True)
class IdentifyResult:
    """What :func:`identify_log` found and wrote."""

    identification: Identification
    vehicle: Vehicle
    path: Path
    before: ReplayErrors | None
    after: ReplayErrors | None
    validation_error: str | None


def base_vehicle(reference: str) -> Vehicle:
    """A library vehicle by name, or a vehicle file (a path ending in ``.toml``)."""
    return read_vehicle_file(reference) if reference.endswith(".toml") else vehicle(reference)


def fitted_vehicle(found: Identification, base: Vehicle, source: str, name: str) -> Vehicle:
    """``base`` with the values ``found`` determined, each citing the log ``source``.

    The values the log does not determine keep the base's entry, with a note saying why; the
    gains stay the base's (not tuned for the fitted vehicle: ``quadsim tune`` does that).
    """
    values = {section: dict(entries) for section, entries in base.values.items()}
    for estimate in found.estimates.values():
        section, key = estimate.name.split(".")
        index = None
        if key.endswith("]"):
            key, index = key[:-3], int(key[-2])
        old = values[section].get(key)
        if estimate.determined:
            number = estimate.value
            published = (f"{number:.6g}" if estimate.std == 0.0
                         else f"fitted {estimate.fitted:.6g} ± {estimate.std:.2g}")  # fmt: skip
            if index is not None:  # one axis of a vector: the others stay the base's
                vector = list(old.value)
                vector[index] = number
                number = tuple(vector)
                published = f"axis {index}: {published}"
                if old.source == "log":  # a second axis of one already fitted
                    published = f"{old.published}; {published}"
            values[section][key] = Value(number, "log", published, estimate.reason)
        elif old is not None:
            note = f"not determined by the log: {estimate.reason}"
            values[section][key] = dataclasses.replace(old, note=f"{old.note} {note}".strip())
        elif key == "thrust_curve":  # the log's THR_MDL_FAC, which the fit kept
            values[section][key] = Value(estimate.value, "log", "THR_MDL_FAC", estimate.reason)
    sources = {**base.sources, "log": source}
    return dataclasses.replace(
        base, name=name, title=f"{base.title}, identified from a flight log", sources=sources,
        values=values,
        note=(f"{base.note} Fitted by quadsim identify from the flight log [log]: the values "
              "citing it were fitted, the others are the base vehicle's (each says why); the "
              "gains are the base's, not tuned for this vehicle.").strip(),
    )  # fmt: skip


def _flight(log: str, work: Path) -> LoggedFlight:
    """The log as a :class:`LoggedFlight`: a run folder as it is, a ULog imported into ``work``."""
    path = Path(log)
    if path.is_dir():
        return read_logged_flight(path)
    if not path.exists():
        raise ValueError(f"{log!r}: no such file or folder")
    from quadsim.logs.importing import import_log

    import_log(path, work)
    return read_logged_flight(work)


def _source(flight: LoggedFlight, log: str, argv: str) -> str:
    """The citation of the log: its file and SHA-256, and the command that fitted it."""
    record = flight.document.get("log", {})
    digest = record.get("sha256", "not recorded")
    return (f"the flight log {record.get('file', log)} (SHA-256 {digest}), fitted by `{argv}` "
            "(docs/flight-logs.md)")  # fmt: skip


def identify_log(log: str, reference: str, out: str | Path, *, mass: float | None = None,
                 argv: str = "quadsim identify") -> IdentifyResult:  # fmt: skip
    """Fit the vehicle ``reference`` (a library name or a vehicle file) to the log ``log`` (a
    run folder of ``quadsim log``, or a ULog), write it to ``out``, validate it.

    Raises
    ------
    ValueError
        In one line, before anything is written: an ``out`` quadsim did not write, an
        unknown vehicle, a log that cannot be read or fitted.
    """
    out = Path(out)
    if out.suffix != ".toml":
        raise ValueError(f"--out: {str(out)!r} must be a .toml file")
    if out.exists() and not out.read_text(encoding="utf-8", errors="replace").startswith(
        f"# {HEADER}"
    ):
        raise ValueError(f"--out: {str(out)!r} exists and was not written by quadsim identify")
    if not out.parent.is_dir():
        raise ValueError(f"--out: the folder {str(out.parent)!r} does not exist")
    base = base_vehicle(reference)
    with tempfile.TemporaryDirectory(prefix="quadsim-identify-") as work:
        flight = _flight(log, Path(work))
        found = identify(flight, base, mass=mass)
        fitted = fitted_vehicle(found, base, _source(flight, log, argv), out.stem)
        text = vehicle_toml(fitted, header=f"{HEADER} from {log}.\n{argv}")
        try:  # the file must fly: the checks of every vehicle file, before it is written
            parse_vehicle(out.stem, tomllib.loads(text))
        except ValueError as error:
            raise ValueError(
                f"identify: the fitted values do not make a vehicle: {error}"
            ) from None
        with atomic_open(out) as handle:
            handle.write(text)
        rotors = flight.rotors if flight.rotors is not None else px4_quad_x(
            base.params.arm_length)  # fmt: skip
        log_curve = float(flight.parameters.get("THR_MDL_FAC", 0.0))
        before = after = error = None
        try:
            before = replay_model(flight, reference if reference.endswith(".toml") else base.name,
                                  Actuation.of_vehicle(base, rotors, log_curve),
                                  within=found.held_out)  # fmt: skip
            after = replay_model(flight, out, Actuation.of_vehicle(fitted, rotors, found.curve),
                                 within=found.held_out)  # fmt: skip
        except ValueError as failure:  # a held-out part too short to replay: said, not fatal
            error = str(failure)
    return IdentifyResult(found, fitted, out, before, after, error)
