"""Draw docs/flight-logs.md's model-replay figure and print its identification tables.

1. PX4's SITL log (``tests/data/ulog/sample_px4_events.ulg``, pyulog's test file, BSD 3-clause;
   flown by jMAVSim, whose quadcopter is public: ``tests/data/vehicles/jmavsim_iris.toml``):
   ``quadsim identify`` from the x500 with jMAVSim's 0.8 kg, then the model replayed over the
   whole airborne part of the flight with the x500 as it is, with the x500 fitted to the log,
   and with jMAVSim's own vehicle. The figure: the RMS prediction error by horizon.
2. The x500's simulated flight of ``tests/test_log_identify.py`` (its parameters known): the
   fitted values against the true ones, printed as a Markdown table.

Usage::

    python docs/identify_figure.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from quadsim.logs.actuation import Actuation
from quadsim.logs.fitted_vehicle import fitted_vehicle
from quadsim.logs.identify import identify
from quadsim.logs.importing import import_log
from quadsim.logs.logged_flight import px4_quad_x, read_logged_flight
from quadsim.logs.model_replay import replay_model
from quadsim.physics.vehicles import read_vehicle_file, vehicle, vehicle_toml
from quadsim.report.log_figures import replay_error_figure, write_replay_figure

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "ulog" / "sample_px4_events.ulg"
JMAVSIM = ROOT / "tests" / "data" / "vehicles" / "jmavsim_iris.toml"
OUT = ROOT / "docs" / "figures" / "flight-logs"
HORIZONS = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def _table(found, truth: dict) -> str:
    lines = ["| parameter | true | fitted ± 1 std | error | determined |", "|---|---|---|---|---|"]
    for name, estimate in found.estimates.items():
        if name not in truth:
            continue
        error = (estimate.fitted - truth[name]) / truth[name] if truth[name] else float("nan")
        shown = (
            f"{estimate.fitted:.5g} ± {estimate.std:.2g}" if estimate.std == estimate.std else "—"
        )
        lines.append(f"| `{name}` | {truth[name]:.5g} | {shown} | {error:+.2%} | "
                     f"{'yes' if estimate.determined else 'no: ' + estimate.reason} |")  # fmt: skip
    return "\n".join(lines)


def sitl(work: Path) -> None:
    (work / "log").mkdir()
    import_log(LOG, work / "log")
    flight = read_logged_flight(work / "log")
    x500 = vehicle("x500")
    found = identify(flight, x500, mass=0.8)
    fitted = fitted_vehicle(found, x500, "the SITL log", "x500_fitted")
    path = work / "x500_fitted.toml"
    path.write_text(vehicle_toml(fitted))
    iris = read_vehicle_file(JMAVSIM)
    rotors = flight.rotors if flight.rotors is not None else px4_quad_x(x500.params.arm_length)
    replays = {}
    for label, reference, model in (
        ("x500 as it is (2.06 kg)", "x500", x500),
        ("x500 fitted to the log (0.8 kg)", path, read_vehicle_file(path)),
        ("jMAVSim's own quadcopter", JMAVSIM, iris),
    ):
        act = Actuation.of_vehicle(model, rotors, found.curve)
        replays[label] = replay_model(flight, reference, act, horizons=HORIZONS, stride=0.1)
    windows = next(iter(replays.values())).starts.size
    figure = replay_error_figure(
        replays, title=f"PX4 SITL log (jMAVSim): the model replayed over {windows} windows"
    )
    write_replay_figure(figure, OUT / "replay_sitl.png")
    print("SITL, fitted from the x500 with 0.8 kg:")
    for estimate in found.estimates.values():
        print(f"  {estimate.name}: {estimate.value:.5g} ({estimate.reason})")
    for label, replay in replays.items():
        print(f"\n{label}:\n{replay.table()}")


def simulated(work: Path) -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    from log_flights import write_log_folder

    x500 = vehicle("x500")
    p = x500.params
    drag = x500.number("aerodynamics", "linear_drag")
    truth = {"vehicle.thrust_factor": p.thrust_factor, "vehicle.Ix": p.Ix, "vehicle.Iy": p.Iy,
             "vehicle.torque_factor": p.torque_factor, "aerodynamics.linear_drag[0]": drag[0],
             "aerodynamics.linear_drag[1]": drag[1], "actuator.thrust_curve": 0.0,
             "actuator.time_constant": x500.number("actuator", "time_constant")}  # fmt: skip
    for rate in (10.0, 250.0):
        write_log_folder(work / f"sim{rate:g}", motor_rate=rate)
        found = identify(read_logged_flight(work / f"sim{rate:g}"), x500)
        print(f"\nThe x500's simulated flight, motors logged at {rate:g} Hz:")
        print(_table(found, truth))


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as folder:
        sitl(Path(folder))
        simulated(Path(folder))


if __name__ == "__main__":
    main()
