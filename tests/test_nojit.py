"""A flight under ``NUMBA_DISABLE_JIT=1`` (plain Python) equals the compiled one, bit for bit.

The docs say quadsim runs without the JIT, for debugging; the README says the
interpreted fused multiply-add is computed exactly (rationals, or ``math.fma``), as the
hardware's one rounding does, and every other operation is IEEE arithmetic in the same
order, so no tolerance is needed: the interpreted log must equal the compiled one in
every bit. Flights of 0.05 s (51 samples) keep the interpreter's run to a few seconds;
the scenarios cover every controller, both bodies, RK4, the rotor actuator, turbulence
and sensor noise (random streams), and use only compiled variants the examples use.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from quadsim.io.scenario_file import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("seed", "quaternion", "motors", "turbulence", "sensors", "pid_anti_windup",
             "cascade_circle", "geometric_flip_recovery", "open_loop_table")  # fmt: skip

_FLY = """
import dataclasses, sys
import numpy as np
from quadsim.io.scenario_file import load_scenario
out = {}
for name in sys.argv[2:]:
    spec = load_scenario(f"scenarios/{name}.toml")
    scenario = dataclasses.replace(spec.scenario, duration=0.05, step_time=0.0)
    out[name] = dataclasses.replace(spec, scenario=scenario).simulate().log
np.savez(sys.argv[1], **out)
"""


def short(name: str):
    spec = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario = dataclasses.replace(spec.scenario, duration=0.05, step_time=0.0)
    return dataclasses.replace(spec, scenario=scenario)


def test_interpreted_flights_equal_the_compiled_ones_bit_for_bit(tmp_path):
    target = tmp_path / "interpreted.npz"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONWARNINGS": "ignore"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    completed = subprocess.run(
        [sys.executable, "-c", _FLY, str(target), *SCENARIOS],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert completed.returncode == 0, completed.stderr
    interpreted = np.load(target)
    for name in SCENARIOS:
        compiled = short(name).simulate().log
        assert compiled.shape == (51, interpreted[name].shape[1]), name
        # Same bits, NaN where NaN (the log's unused columns).
        np.testing.assert_array_equal(interpreted[name], compiled, err_msg=name, strict=True)
        assert np.isfinite(compiled[:, :12]).all(), name
    # The flights did move: not a comparison of two zero logs.
    assert np.abs(interpreted["seed"][-1, 2]) > 0.0
