"""The Lissajous trajectory against its hand derivation, from Python and from a scenario file.

Hand derivation, without a ramp, θ = ωt with ω = 2π / period, for each axis a:

    p_a = c_a + A_a sin(n_a ω t + φ_a)
    v_a = A_a n_a ω cos(n_a ω t + φ_a)
    a_a = -A_a (n_a ω)² sin(n_a ω t + φ_a)
    j_a = -A_a (n_a ω)³ cos(n_a ω t + φ_a)
    s_a = A_a (n_a ω)⁴ sin(n_a ω t + φ_a)

With a ramp of duration T the phase rate rises as ω S(t/T), S the 7th-order smoothstep,
so θ(T) = ωT/2 and after the ramp θ = ω (t - T/2): the same closed forms at t - T/2.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from quadsim.analysis.tracking import tracking_errors
from quadsim.control.trajectories import FigureEight, Lissajous
from quadsim.io.scenario_file import ScenarioFileError, load_scenario, run_spec_from_dict

ROOT = Path(__file__).resolve().parents[1]
SEMI_AXES = np.array([1.0, 0.8, 0.3])
HARMONICS = np.array([3.0, 2.0, 1.0])
PHASE = np.array([0.2, -0.4, 1.1])
CENTER = np.array([0.5, -0.5, 1.5])
PERIOD = 7.0
SAMPLE_TIMES = np.array([0.0, 0.3, 1.7, 2.9, 4.4, 6.8, 11.05])


def closed_form(t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Position through snap, (n, 3) each, from the derivation in the module's docstring."""
    rate = HARMONICS * 2.0 * math.pi / PERIOD  # n_a ω (rad/s)
    angle = rate * t[:, None] + PHASE
    sin, cos = np.sin(angle), np.cos(angle)
    return (
        CENTER + SEMI_AXES * sin,
        SEMI_AXES * rate * cos,
        -SEMI_AXES * rate**2 * sin,
        -SEMI_AXES * rate**3 * cos,
        SEMI_AXES * rate**4 * sin,
    )


def lissajous(**kw) -> Lissajous:
    return Lissajous(
        semi_axes=tuple(SEMI_AXES), harmonics=tuple(HARMONICS), period=PERIOD,
        phase=tuple(PHASE), center=tuple(CENTER), **kw,
    )  # fmt: skip


def test_position_velocity_acceleration_jerk_snap_are_the_hand_derivation():
    sample = lissajous().sample(SAMPLE_TIMES)
    flown = (sample.position, sample.velocity, sample.acceleration, sample.jerk, sample.snap)
    for name, got, want in zip(
        ("p", "v", "a", "j", "s"), flown, closed_form(SAMPLE_TIMES), strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(sample.yaw, 0.0)
    np.testing.assert_array_equal(sample.yaw_rate, 0.0)


def test_after_the_ramp_it_is_the_derivation_half_a_ramp_late_and_it_starts_at_rest():
    ramp = 2.0
    t = SAMPLE_TIMES
    sample = lissajous(ramp_time=ramp).sample(t)
    after = t >= ramp
    flown = (sample.position, sample.velocity, sample.acceleration, sample.jerk, sample.snap)
    for got, want in zip(flown, closed_form(t[after] - ramp / 2), strict=True):
        np.testing.assert_allclose(got[after], want, rtol=1e-10, atol=1e-10)
    start = lissajous(ramp_time=ramp).sample(0.0)
    np.testing.assert_allclose(start.position[0], CENTER + SEMI_AXES * np.sin(PHASE), atol=1e-15)
    for derivative in (start.velocity, start.acceleration, start.jerk):
        np.testing.assert_array_equal(derivative, 0.0)


def test_velocity_and_acceleration_are_the_derivatives_of_the_position():
    """Central differences of the sampled position, through the ramp and after it."""
    path = lissajous(ramp_time=1.5)
    t = np.linspace(0.2, 9.0, 45)
    h = 1e-4
    ahead, behind, here = path.sample(t + h), path.sample(t - h), path.sample(t)
    velocity = (ahead.position - behind.position) / (2 * h)
    acceleration = (ahead.position - 2 * here.position + behind.position) / h**2
    np.testing.assert_allclose(here.velocity, velocity, atol=1e-6)
    np.testing.assert_allclose(here.acceleration, acceleration, atol=1e-4)


def test_with_harmonics_one_and_two_it_is_the_figure_eight():
    t = np.linspace(0.0, 12.0, 241)
    eight = FigureEight(size=2.0, period=8.0, ramp_time=1.0).sample(t)
    same = Lissajous(semi_axes=(2.0, 1.0, 0.0), harmonics=(1.0, 2.0, 0.0), period=8.0,
                     ramp_time=1.0).sample(t)  # fmt: skip
    for got, want in zip(same, eight, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"harmonics": (1.0, -2.0, 0.0)}, "harmonics.y"),
        ({"semi_axes": (1.0, math.nan, 0.0)}, "semi_axes.y"),
        ({"phase": (0.0, 0.0)}, "phase"),
        ({"period": 0.0}, "period"),
        ({"ramp_time": -1.0}, "ramp_time"),
    ],
)
def test_bad_values_are_refused_naming_the_field(changes, field):
    values = dict(semi_axes=(1.0, 1.0, 0.0), harmonics=(1.0, 2.0, 0.0), period=5.0) | changes
    with pytest.raises(ValueError, match=rf"^{field}\b"):
        Lissajous(**values)


LISSAJOUS_FILE = {
    "controller": {"type": "cascade"},
    "trajectory": {
        "type": "lissajous",
        "semi_axes": [1.0, 0.8, 0.3],
        "harmonics": [3.0, 2.0, 1.0],
        "period": 20.0,
    },
}


def test_a_scenario_file_builds_it_from_its_record():
    run = run_spec_from_dict(LISSAJOUS_FILE)
    assert run.options.trajectory == Lissajous(
        semi_axes=(1.0, 0.8, 0.3), harmonics=(3.0, 2.0, 1.0), period=20.0
    )


@pytest.mark.parametrize(
    ("changes", "key", "reason"),
    [
        ({"harmonics": [1.0, -1.0, 0.0]}, "trajectory.harmonics[1]", "must be non-negative"),
        ({"semi_axes": None}, "trajectory.semi_axes", "missing (required)"),
        ({"radius": 1.0}, "trajectory.radius", "not used by trajectory.type = 'lissajous'"),
        ({"type": "lisajous"}, "trajectory.type", "did you mean 'lissajous'?"),
    ],
)
def test_a_scenario_file_is_refused_naming_the_key(changes, key, reason):
    trajectory = {**LISSAJOUS_FILE["trajectory"], **changes}
    trajectory = {name: value for name, value in trajectory.items() if value is not None}
    with pytest.raises(ScenarioFileError) as caught:
        run_spec_from_dict({**LISSAJOUS_FILE, "trajectory": trajectory})
    assert caught.value.key == key
    assert reason in caught.value.reason


def test_the_cascade_follows_the_example_within_6_cm_rms():
    """scenarios/cascade_lissajous.toml: a 3:2:1 knot 2 m by 1.6 m by 0.6 m in 20 s.

    Measured: RMS 0.044 m, largest 0.071 m (mostly x, the fastest axis, n = 3).
    """
    run = load_scenario(ROOT / "scenarios" / "cascade_lissajous.toml")
    result = run.simulate()
    assert result.success
    reference = run.options.trajectory.reference_table(result.t)
    metrics = tracking_errors(result.t, result.states[:, :3], reference)
    assert metrics.rms < 0.06
    assert metrics.max < 0.1
    # It flew the whole knot: the path spans the curve's extent on every axis.
    np.testing.assert_allclose(np.ptp(result.states[:, :3], axis=0), 2 * SEMI_AXES, rtol=0.1)
