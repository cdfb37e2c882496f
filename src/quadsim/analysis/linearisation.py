"""Linear analysis of the seed's model: Jacobians, closed-loop channels, state-space models.

:func:`linearize` differentiates the seed's Euler-angle rigid body, eqs. (16),
(19) and (24), as compiled once in :func:`quadsim.physics.dynamics.euler_body_derivative`,
about any operating point: x' = f(x, u) becomes x' ≈ f(x0, u0) + A (x - x0) +
B (u - u0) (the computation is :func:`quadsim.physics.jacobian.body_jacobians`,
which the LQR's design in :mod:`quadsim.control.lqr` also calls). The Jacobians
come from central differences refined by Richardson extrapolation (Ridders'
algorithm), which also estimates their error; no equation of the model is written
again here.

:func:`channel_loops` closes the seed's four PD loops, eqs. (25)-(28), around
the hover linearisation and returns each channel's 2 x 2 closed loop with its
poles, damping ratio and natural frequency. The loops are the continuous-time
idealisation of the sampled controller: the backward difference of eq. (31)
becomes the true derivative and the zero-order hold of the control is ignored,
which is accurate while the loops are slow against the control interval (the
seed's 1 ms against time constants of 0.1 s and more).

python-control is optional: ``to_statespace`` methods import it when called.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadsim._jit import layout
from quadsim._util.validation import require_floats
from quadsim.physics.jacobian import METHODS, body_jacobians
from quadsim.physics.params import Preset, ThrustLaw, preset
from quadsim.sim.scenario import CHANNEL_STATE_INDEX

#: The seed PD's gains of each channel: (channel, proportional, derivative).
SEED_PD_CHANNEL_GAINS = (
    ("altitude", "kp_z", "kd_z"),
    ("roll", "kp_phi", "kd_phi"),
    ("pitch", "kp_theta", "kd_theta"),
    ("yaw", "kp_psi", "kd_psi"),
)
#: Rate state of each channel, aligned with :data:`quadsim.sim.scenario.CHANNELS`: at hover
#: the Euler-angle rates of eq. (19) are the body rates, and z' is vz.
CHANNEL_RATE_INDEX = (layout.VZ, layout.P, layout.Q, layout.R)
#: Input each channel's PD drives, eqs. (25)-(28).
CHANNEL_INPUT_INDEX = (layout.U1, layout.U2, layout.U3, layout.U4)


def _control_module():
    """python-control, or an ImportError that says how to get it."""
    try:
        import control
    except ImportError as error:
        raise ImportError(
            "to_statespace needs python-control: pip install control "
            "(or install quadsim with its test extras, pip install -e '.[test]')"
        ) from error
    return control


@dataclass(frozen=True, eq=False)
class Linearization:
    """The seed's rigid body linearised about an operating point.

    x' ≈ ``derivative`` + A (x - ``state``) + B (u - ``inputs``), with x the 12
    states of :data:`quadsim._jit.layout.STATE_NAMES` and u = (U1, U2, U3, U4).

    Attributes
    ----------
    A : numpy.ndarray, shape (12, 12)
        ∂f/∂x at the operating point (SI units: 1/s, m/s² per rad, ...).
    B : numpy.ndarray, shape (12, 4)
        ∂f/∂u at the operating point (1/kg for U1, 1/(kg m²) for U2..U4).
    state : numpy.ndarray, shape (12,)
        The operating point's state (m, m/s, rad, rad/s).
    inputs : numpy.ndarray, shape (4,)
        The operating point's inputs U1 (N), U2, U3, U4 (N m).
    derivative : numpy.ndarray, shape (12,)
        f(state, inputs); zero at an equilibrium such as hover.
    state_names, input_names : tuple of str
        Row and column labels.
    method : str
        ``"richardson"`` or ``"central"`` (see :func:`linearize`).
    A_error, B_error : numpy.ndarray
        Estimated absolute error of each entry of A and B (Ridders' estimate);
        NaN for ``method="central"``, which gives none.
    config : str
        Name of the configuration linearised.
    """

    A: np.ndarray
    B: np.ndarray
    state: np.ndarray
    inputs: np.ndarray
    derivative: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    method: str
    A_error: np.ndarray
    B_error: np.ndarray
    config: str

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A (1/s): the open-loop modes about the operating point."""
        return np.linalg.eigvals(self.A)

    def to_statespace(self, outputs: Sequence[str] | None = None):
        """The linearisation as a python-control state-space model.

        Parameters
        ----------
        outputs : sequence of str, optional
            State names to output (C selects them, D = 0); default every state.

        Returns
        -------
        control.StateSpace
            States, inputs and outputs named. It describes deviations from the
            operating point; away from an equilibrium the drift ``derivative``
            is not part of it.

        Raises
        ------
        ImportError
            If python-control is not installed.
        ValueError
            If an output is not a state name.
        """
        control = _control_module()
        names = self.state_names if outputs is None else tuple(outputs)
        if isinstance(outputs, str) or not names:
            raise ValueError(
                f"outputs must be a non-empty sequence of state names, got {outputs!r}"
            )
        for name in names:
            if name not in self.state_names:
                raise ValueError(
                    f"outputs: unknown state {name!r}; states are {', '.join(self.state_names)}"
                )
        C = np.zeros((len(names), self.A.shape[0]))
        for row, name in enumerate(names):
            C[row, self.state_names.index(name)] = 1.0
        D = np.zeros((len(names), self.B.shape[1]))
        return control.ss(
            self.A, self.B, C, D,
            states=list(self.state_names), inputs=list(self.input_names), outputs=list(names),
            name=f"{self.config} linearised",
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class ChannelLoop:
    """One of the seed's PD loops closed around the hover linearisation.

    The state is (y, y'), the channel's variable and its rate; the input is the
    setpoint; the output is y. With the derivative on the measurement (eq. (29))
    the loop y'' = b (Kp (r - y) - Kd y') has no zero, so it is the standard
    second-order system wn² / (s² + 2 ζ wn s + wn²).

    Attributes
    ----------
    channel : str
        ``"altitude"``, ``"roll"``, ``"pitch"`` or ``"yaw"``.
    state_names : tuple of str
        The two states, e.g. ``("z", "vz")`` or ``("phi", "p")``.
    setpoint_name : str
        The input, e.g. ``"z_des"``.
    kp, kd : float
        The channel's PD gains (units of :class:`quadsim.physics.params.PDGains`).
    plant_gain : float
        b: the channel's acceleration per unit of PD output (1 for the
        acceleration thrust law; 1/m for the force law; 1/I for attitude).
    A : numpy.ndarray, shape (2, 2)
        [[0, 1], [-b Kp, -b Kd]] (1/s², 1/s).
    B, C, D : numpy.ndarray
        Shapes (2, 1), (1, 2), (1, 1): setpoint in, the variable out.
    poles : numpy.ndarray, shape (2,)
        Eigenvalues of A (1/s), complex.
    damping_ratio : float
        ζ = -(p1 + p2) / (2 wn); ≥ 1 for two real poles. NaN if wn = 0.
    natural_frequency : float
        wn = sqrt(p1 p2) (rad/s); 0 if p1 p2 ≤ 0 (a pole at or beyond the origin).
    characteristic_polynomial : numpy.ndarray, shape (3,)
        Coefficients of det(s I - A) = s² + b Kd s + b Kp, highest power first.
    """

    channel: str
    state_names: tuple[str, str]
    setpoint_name: str
    kp: float
    kd: float
    plant_gain: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    poles: np.ndarray
    damping_ratio: float
    natural_frequency: float
    characteristic_polynomial: np.ndarray

    @property
    def overshoot(self) -> float:
        """Overshoot (%) of the loop's unit step: 100 exp(-π ζ / sqrt(1 - ζ²)) for ζ < 1.

        Exact for this loop, which has no zero; 0 for ζ ≥ 1; NaN when the loop
        is not stable (ζ ≤ 0 or undefined).
        """
        zeta = self.damping_ratio
        if not zeta > 0.0:
            return math.nan
        if zeta >= 1.0:
            return 0.0
        return 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))

    def to_statespace(self):
        """The loop as a python-control state-space model (setpoint in, variable out).

        Raises
        ------
        ImportError
            If python-control is not installed.
        """
        control = _control_module()
        return control.ss(
            self.A, self.B, self.C, self.D,
            states=list(self.state_names), inputs=[self.setpoint_name],
            outputs=[self.state_names[0]], name=f"{self.channel} loop",
        )  # fmt: skip


def _resolve(config: str | Preset) -> Preset:
    chosen = preset(config) if isinstance(config, str) else config
    if not isinstance(chosen, Preset):
        raise ValueError(f"config must be a preset name or a Preset, got {config!r}")
    return chosen


def hover_inputs(config: str | Preset = "script") -> tuple[float, float, float, float]:
    """Inputs that hold the vehicle in hover: U1 = m g (N), no torque."""
    vehicle = _resolve(config).vehicle
    return (vehicle.mass * vehicle.g, 0.0, 0.0, 0.0)


def linearize(
    config: str | Preset = "script",
    state: Sequence[float] | None = None,
    inputs: Sequence[float] | None = None,
    *,
    method: str = "richardson",
) -> Linearization:
    """Linearise the seed's Euler-angle rigid body, eqs. (16), (19), (24), about a point.

    Parameters
    ----------
    config : str or Preset
        A preset name (``"script"``, ``"report"``) or a Preset; only its vehicle
        enters the model.
    state : sequence of 12 float, optional
        Operating state in the order of :data:`quadsim._jit.layout.STATE_NAMES`
        (m, m/s, rad, rad/s); default all zero.
    inputs : sequence of 4 float, optional
        Operating inputs U1 (N), U2, U3, U4 (N m); default hover, U1 = m g.
    method : {"richardson", "central"}
        ``richardson`` (default): central differences extrapolated to zero step
        (Ridders' algorithm), with an error estimate per entry (1e-15 to 1e-12
        on this model at the points tested). ``central``: one plain
        central difference per entry at step 1e-6 max(1, |value|), error about
        1e-9 relative, no estimate.

    Returns
    -------
    Linearization
        A, B, the operating point and the drift f(x0, u0).

    Raises
    ------
    ValueError
        For a state or inputs of the wrong length or not finite (naming the
        entry), an unknown method, or a pitch at gimbal lock (cos θ = 0, where
        eq. (19) is singular).
    """
    chosen = _resolve(config)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, METHODS))}; got {method!r}")
    x0 = (0.0,) * layout.N_STATE if state is None else state
    u0 = hover_inputs(chosen) if inputs is None else inputs
    x0 = require_floats("state", x0, layout.STATE_NAMES)
    u0 = require_floats("inputs", u0, layout.INPUT_NAMES)
    jacobians = body_jacobians(tuple(chosen.vehicle.to_array()), x0, u0, method)
    return Linearization(
        A=jacobians.A,
        B=jacobians.B,
        state=jacobians.state,
        inputs=jacobians.inputs,
        derivative=jacobians.derivative,
        state_names=layout.STATE_NAMES,
        input_names=layout.INPUT_NAMES,
        method=method,
        A_error=jacobians.A_error,
        B_error=jacobians.B_error,
        config=chosen.name,
    )


def _output_scale(chosen: Preset, channel_index: int) -> float:
    """Input per unit of a PD output at hover: m for the script's thrust law, else 1."""
    if channel_index == 0 and chosen.thrust_law is ThrustLaw.ACCELERATION:
        return chosen.vehicle.mass
    return 1.0


def seed_pd_feedback(
    config: str | Preset, linearization: Linearization
) -> tuple[np.ndarray, np.ndarray]:
    """The seed's PD loops, eqs. (25)-(28), linearised at hover: δu = K δx + K_r r.

    Each loop's output is Kp e - Kd y' with y' the rate of its variable, which
    the linearisation gives as the variable's row of A (z' = vz; the Euler-angle
    rates of eq. (19)). The altitude output becomes thrust through the thrust
    law: δU1 = m (Kp e - Kd z') for the acceleration law (the script's),
    δU1 = Kp e - Kd z' for eq. (25); the tilt compensation 1/(cos φ cos θ) has
    zero slope at hover. The sampled backward difference of eq. (31) is taken
    as the true derivative (continuous-time idealisation).

    Parameters
    ----------
    config : str or Preset
        Gains and thrust law.
    linearization : Linearization
        The plant at hover.

    Returns
    -------
    K : numpy.ndarray, shape (4, 12)
        Feedback from the state deviation to the inputs.
    K_r : numpy.ndarray, shape (4, 4)
        Gain from the setpoints (z, phi, theta, psi) to the inputs.
    """
    chosen = _resolve(config)
    gains = chosen.gains
    K = np.zeros((layout.N_INPUT, layout.N_STATE))
    K_r = np.zeros((layout.N_INPUT, layout.N_SETPOINT))
    for c, (_, kp_name, kd_name) in enumerate(SEED_PD_CHANNEL_GAINS):
        kp, kd = getattr(gains, kp_name), getattr(gains, kd_name)
        index, row = CHANNEL_STATE_INDEX[c], CHANNEL_INPUT_INDEX[c]
        scale = _output_scale(chosen, c)
        K[row] = -scale * kd * linearization.A[index]
        K[row, index] -= scale * kp
        K_r[row, c] = scale * kp
    return K, K_r


def _damping(poles: np.ndarray) -> tuple[float, float]:
    """Damping ratio and natural frequency (rad/s) of a pair of poles."""
    product = float((poles[0] * poles[1]).real)
    total = float((poles[0] + poles[1]).real)
    if product <= 0.0:
        return math.nan, 0.0
    wn = math.sqrt(product)
    return -total / (2.0 * wn), wn


def channel_loops(config: str | Preset = "script") -> dict[str, ChannelLoop]:
    """Each seed PD loop closed around the hover linearisation of ``config``.

    The closed loop A + B K, B K_r (:func:`seed_pd_feedback`) decouples at hover
    into the four channels: altitude (z, vz), roll (φ, p), pitch (θ, q) and
    yaw (ψ, r); each block is returned with its poles and damping. For the
    script's thrust law z'' = Kp e - Kd z'; for eq. (25) z'' = (Kp e - Kd z')/m;
    attitude I φ'' = Kp e - Kd φ' and likewise. These are continuous-time
    idealisations of the sampled PD (see the module's notes).

    Parameters
    ----------
    config : str or Preset
        Vehicle, gains and thrust law.

    Returns
    -------
    dict of str to ChannelLoop
        Keyed by channel, in the order of :data:`quadsim.sim.scenario.CHANNELS`.
    """
    chosen = _resolve(config)
    plant = linearize(chosen)
    K, K_r = seed_pd_feedback(chosen, plant)
    A_cl = plant.A + plant.B @ K
    B_cl = plant.B @ K_r
    loops = {}
    for c, (channel, kp_name, kd_name) in enumerate(SEED_PD_CHANNEL_GAINS):
        block = [CHANNEL_STATE_INDEX[c], CHANNEL_RATE_INDEX[c]]
        A = A_cl[np.ix_(block, block)]
        poles = np.linalg.eigvals(A).astype(complex)
        # Conjugate pairs first positive imaginary part; real poles slowest first.
        poles = poles[np.lexsort((-poles.imag, -poles.real))]
        zeta, wn = _damping(poles)
        kp, kd = getattr(chosen.gains, kp_name), getattr(chosen.gains, kd_name)
        scale = _output_scale(chosen, c)
        loops[channel] = ChannelLoop(
            channel=channel,
            state_names=(layout.STATE_NAMES[block[0]], layout.STATE_NAMES[block[1]]),
            setpoint_name=layout.SETPOINT_NAMES[c],
            kp=kp,
            kd=kd,
            plant_gain=float(plant.B[CHANNEL_RATE_INDEX[c], CHANNEL_INPUT_INDEX[c]] * scale),
            A=A,
            B=B_cl[block, c].reshape(2, 1),
            C=np.array([[1.0, 0.0]]),
            D=np.zeros((1, 1)),
            poles=poles,
            damping_ratio=zeta,
            natural_frequency=wn,
            characteristic_polynomial=np.poly(A),
        )
    return loops


# --- Text output of ``quadsim linearize`` -------------------------------------------
def _number(value: float) -> str:
    """A matrix entry, compactly: 0 for zero, 4 significant digits otherwise."""
    if value == 0.0:
        return "0"
    return f"{value:.4g}"


def format_matrix(matrix: np.ndarray, rows: Sequence[str], columns: Sequence[str]) -> str:
    """A matrix as text with labelled rows and columns, zeros shown as ``0``.

    Entries below 1e-12 times the largest are shown as 0: they are the
    linearisation's rounding, not the model's.
    """
    largest = float(np.max(np.abs(matrix))) if matrix.size else 0.0
    cleaned = np.where(np.abs(matrix) <= 1e-12 * largest, 0.0, matrix)
    cells = [[_number(float(v)) for v in row] for row in cleaned]
    width = max([len(c) for row in cells for c in row] + [len(c) for c in columns])
    label = max(len(r) for r in rows)
    lines = [" " * label + "".join(f" {c:>{width}}" for c in columns)]
    for name, row in zip(rows, cells, strict=True):
        lines.append(f"{name:<{label}}" + "".join(f" {c:>{width}}" for c in row))
    return "\n".join(lines)


def format_complex(value: complex) -> str:
    """A pole or eigenvalue (1/s): 4 significant digits, imaginary part only if non-zero."""
    if value.imag == 0.0:
        return _number(value.real)
    sign = "+" if value.imag > 0 else "-"
    return f"{_number(value.real)}{sign}{abs(value.imag):.4g}j"


def format_eigenvalues(values: np.ndarray, scale: float) -> str:
    """Eigenvalues, sorted, with those below 1e-9 ``scale`` shown as 0."""
    tolerance = 1e-9 * max(scale, 1.0)
    shown = [
        complex(
            0.0 if abs(v.real) <= tolerance else v.real, 0.0 if abs(v.imag) <= tolerance else v.imag
        )
        for v in np.asarray(values, dtype=complex)
    ]
    shown.sort(key=lambda v: (v.real, v.imag))
    return ", ".join(format_complex(v) for v in shown)


def format_channel_loops(loops: dict[str, ChannelLoop]) -> str:
    """One line per channel: poles, damping ratio, natural frequency, predicted overshoot."""
    header = (
        f"{'channel':<9} {'poles (1/s)':<32} {'zeta':>7} {'wn (rad/s)':>11} {'overshoot (%)':>14}"
    )
    lines = [header, "-" * len(header)]
    for loop in loops.values():
        poles = ", ".join(format_complex(p) for p in loop.poles)
        lines.append(
            f"{loop.channel:<9} {poles:<32} {loop.damping_ratio:>7.4g} "
            f"{loop.natural_frequency:>11.4g} {loop.overshoot:>14.4g}"
        )
    return "\n".join(lines)


def format_linearization(linearization: Linearization) -> str:
    """A, B (labelled) and the open-loop eigenvalues, as ``quadsim linearize`` prints them."""
    scale = float(np.max(np.abs(linearization.A))) if linearization.A.size else 1.0
    parts = [
        "A = df/dx:",
        format_matrix(linearization.A, linearization.state_names, linearization.state_names),
        "",
        "B = df/du:",
        format_matrix(linearization.B, linearization.state_names, linearization.input_names),
        "",
        "open-loop eigenvalues (1/s): " + format_eigenvalues(linearization.eigenvalues(), scale),
    ]
    if linearization.method == "richardson":
        worst = float(np.nanmax(np.concatenate((linearization.A_error, linearization.B_error), 1)))
        parts.append(f"estimated error of A and B (Richardson): {worst:.1e} at most")
    return "\n".join(parts)
