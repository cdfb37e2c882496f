"""Linear-quadratic regulator about hover: its weights, its gain and its compiled law.

The gain comes from quadsim's own model: :func:`quadsim.physics.jacobian.body_jacobians`
linearises the Euler-angle body, eqs. (16), (19), (24), at hover (every state 0,
U1 = m g) as x' = A x + B u, and the continuous-time algebraic Riccati equation

    A^T P + P A - P B R^-1 B^T P + Q = 0

(:func:`scipy.linalg.solve_continuous_are`) gives K = R^-1 B^T P, which minimises
the integral of e^T Q e + du^T R du. The continuous equation, not the discrete
one, because the controller runs at the plant's 1 kHz by default, two orders of
magnitude above the closed loop's bandwidth, where the two gains agree; the
continuous gain is then one design for every control rate and matches
``control.lqr``, the textbook's and python-control's definition, which the tests
check it against.

The law at each control sample (:func:`lqr_control`) is

    U = U_hover - K (x - x_ref),   U_hover = (m g, 0, 0, 0),

with x_ref = (0, 0, z_des, 0, 0, 0, phi_des, theta_des, psi_des, 0, 0, 0) from the
setpoints, as the seed's PD loops take them. U1 is divided by cos(phi) cos(theta),
as in eq. (25), so that the vertical thrust is the linear design's at any tilt:
at hover this changes nothing, and without it the seed's 1 rad roll and pitch
steps would leave 29 % of the thrust vertical and the vehicle sinking.

The lateral states x, y, vx, vy: with their four weights 0 (the default) they are
left out of the design (the hover linearisation of the other eight states does
not depend on them), their columns of K are 0, and the regulator flies the seed's
four channels, whose attitude setpoints it can then hold. With weights on x and y
it also holds the position (0, 0): a vehicle started away from it flies a
position step back, and roll and pitch setpoints only disturb it for a while.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.trig import cos
from quadsim._util.declare import param
from quadsim.control.config import Configuration
from quadsim.physics.jacobian import body_jacobians

#: The states the design leaves out when their weights are all 0.
LATERAL_STATES = (layout.X, layout.Y, layout.VX, layout.VY)
#: The others, the seed's four channels and their rates.
CHANNEL_STATES = tuple(i for i in range(layout.N_STATE) if i not in LATERAL_STATES)

#: Default state weights, Bryson's rule 1 / (largest acceptable error)^2: position 0
#: (x, y left out), altitude 0.1 m, vertical speed 0.5 m/s, angles 0.1 rad, rates 1 rad/s.
DEFAULT_Q = (0.0, 0.0, 100.0, 0.0, 0.0, 4.0, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0)
#: Default input weights, 1 / (largest acceptable input)^2: 2 N of thrust, 0.1 N m of
#: roll and pitch torque, 0.05 N m of yaw torque.
DEFAULT_R = (0.25, 100.0, 100.0, 400.0)


@dataclass(frozen=True)
class LQRController(Configuration):
    """The weights of the linear-quadratic regulator about hover (:mod:`quadsim.control.lqr`).

    Parameters
    ----------
    q : tuple of 12 float
        Diagonal of Q, one weight per state in the order of
        :data:`quadsim._jit.layout.STATE_NAMES` (x, y, z, vx, vy, vz, phi, theta,
        psi, p, q, r), in 1/m^2, s^2/m^2, 1/rad^2 and s^2/rad^2; >= 0. The
        weights of x, y, vx, vy are either all 0 (the default: position is not
        regulated) or include x and y.
    r : tuple of 4 float
        Diagonal of R, one weight per input U1 (1/N^2), U2, U3, U4 (1/(N m)^2); > 0.
        Only the ratios of the weights matter.
    """

    prefix: ClassVar[str] = "lqr"
    doc: ClassVar[str] = (
        "the LQR's weights (Bryson's rule by default; the gain comes from the linearisation "
        "at hover)"
    )
    #: Its kernel block: the gain K, which needs the vehicle (:meth:`block`).
    kernel_extra: ClassVar[tuple[tuple[str, int], ...]] = (
        ("gain", layout.N_INPUT * layout.N_STATE),
    )

    q: tuple[float, ...] = param(
        DEFAULT_Q, kind="vector", labels=layout.STATE_NAMES, low=0.0, kernel=False,
        doc="diagonal of Q, one weight per state; x, y, vx, vy all 0 (no position "
        "regulation) or x and y weighted",
        unit="1/m², s²/m², 1/rad², s²/rad²", library="lqr.q",
    )  # fmt: skip
    r: tuple[float, ...] = param(
        DEFAULT_R, kind="vector", labels=layout.INPUT_NAMES, positive=True, kernel=False,
        doc="diagonal of R, one weight per input; only the ratios of the weights matter",
        unit="1/N², 1/(N m)²", library="lqr.r",
    )  # fmt: skip

    def validate(self) -> None:
        lateral = [self.q[i] for i in LATERAL_STATES]
        if any(lateral) and not (self.q[layout.X] > 0.0 and self.q[layout.Y] > 0.0):
            raise ValueError(
                "lqr.q: weight x and y, or leave x, y, vx and vy all 0 (a weighted "
                "velocity alone leaves the position drifting, with no stabilising gain)"
            )

    def scaled(self, mass: float, inertia: tuple[float, float, float]) -> LQRController:
        """The weights for a vehicle ``mass`` times as heavy with ``inertia`` times the moments
        of inertia (x, y, z): each input's weight over the square of its ratio (U1 a force,
        U2..U4 torques), so that the optimal gain is this one's with each input's row times
        its ratio, and the closed loop (ideal actuator, equal ratios) the same."""
        ratios = (mass, *inertia)
        return LQRController(
            q=self.q, r=tuple(w / (k * k) for w, k in zip(self.r, ratios, strict=True))
        )

    @property
    def regulates_position(self) -> bool:
        """True if the design includes x, y, vx, vy (their weights are not all 0)."""
        return any(self.q[i] for i in LATERAL_STATES)

    def gain(self, par) -> np.ndarray:
        """K (4, 12) for the vehicle ``par`` (kernel layout, the mass the controller assumes).

        Raises
        ------
        ValueError
            If the Riccati equation has no stabilising solution for these weights.
        """
        return lqr_gain(par, self.q, self.r)

    def block(self, par) -> list[float]:
        """The kernel block (from layout.CTRL_BLOCK): K row by row."""
        return [float(v) for v in self.gain(par).ravel()]


def hover_linearisation(par) -> tuple[np.ndarray, np.ndarray]:
    """A (12, 12) and B (12, 4) of the Euler-angle body at hover, U1 = m g.

    Parameters
    ----------
    par : sequence of float
        Vehicle parameters in the kernel layout (layout.PAR_*).
    """
    weight = float(par[layout.PAR_MASS]) * float(par[layout.PAR_G])
    jacobians = body_jacobians(
        tuple(float(v) for v in par), (0.0,) * layout.N_STATE, (weight, 0.0, 0.0, 0.0)
    )
    return jacobians.A, jacobians.B


def lqr_gain(par, q, r) -> np.ndarray:
    """The regulator's gain K (4, 12) about hover; see the module docstring.

    Parameters
    ----------
    par : sequence of float
        Vehicle parameters in the kernel layout, with the mass the controller assumes.
    q, r : sequence of float
        Diagonals of Q (12) and R (4).

    Raises
    ------
    ValueError
        If the Riccati equation has no stabilising solution.
    """
    # Here, not at the top: scipy takes 0.3 s to import and nothing else of the flight
    # loops needs it, so `make reproduce` can compile them before scipy is installed.
    from scipy.linalg import solve_continuous_are

    A, B = hover_linearisation(par)
    q = np.asarray(q, dtype=float)
    states = list(range(layout.N_STATE)) if any(q[list(LATERAL_STATES)]) else list(CHANNEL_STATES)
    A_s, B_s = A[np.ix_(states, states)], B[states, :]
    R = np.diag(np.asarray(r, dtype=float))
    try:
        P = solve_continuous_are(A_s, B_s, np.diag(q[states]), R)
    except (np.linalg.LinAlgError, ValueError) as error:
        raise ValueError(f"lqr: no stabilising gain for these weights ({error})") from None
    K_s = np.linalg.solve(R, B_s.T @ P)
    poles = np.linalg.eigvals(A_s - B_s @ K_s)
    if not np.all(np.isfinite(K_s)) or not np.all(poles.real < 0.0):
        raise ValueError(
            "lqr: no stabilising gain for these weights (weight every state of z, phi, "
            "theta, psi or its rate)"
        )
    K = np.zeros((layout.N_INPUT, layout.N_STATE))
    K[:, states] = K_s
    return K


@njit(cache=True, inline="always")
def _feedback(ctrl, row, e):
    """Row ``row`` of K times the error e: sum_j K[row, j] e[j], j in state order."""
    start = layout.CTRL_BLOCK + row * layout.N_STATE
    total = 0.0
    for j in range(layout.N_STATE):
        total += ctrl[start + j] * e[j]
    return total


@compiled_once()
def lqr_control(state, setpoint, ctrl, par):
    """The regulator's U1..U4 for one sample: U_hover - K (x - x_ref), U1 tilt-compensated.

    Parameters
    ----------
    state : tuple of float
        Measured state, 12 entries (layout.STATE_NAMES).
    setpoint : tuple of float
        z (m), phi, theta, psi (rad) desired.
    ctrl : tuple of float
        The controller array; K from layout.CTRL_BLOCK, row by row.
    par : tuple of float
        The vehicle as the controller assumes it (its mass), layout.PARAM_FIELDS.

    Returns
    -------
    tuple of float
        U1 (N), U2, U3, U4 (N m).
    """
    inline_in_llvm()  # compiled once, on its own; LLVM inlines it into the dispatch
    e = (
        state[layout.X], state[layout.Y], state[layout.Z] - setpoint[layout.SP_Z],
        state[layout.VX], state[layout.VY], state[layout.VZ],
        state[layout.PHI] - setpoint[layout.SP_PHI],
        state[layout.THETA] - setpoint[layout.SP_THETA],
        state[layout.PSI] - setpoint[layout.SP_PSI],
        state[layout.P], state[layout.Q], state[layout.R],
    )  # fmt: skip
    tilt = cos(state[layout.PHI]) * cos(state[layout.THETA])
    U1 = (par[layout.PAR_MASS] * par[layout.PAR_G] - _feedback(ctrl, 0, e)) / tilt
    return U1, -_feedback(ctrl, 1, e), -_feedback(ctrl, 2, e), -_feedback(ctrl, 3, e)


#: What the docs and ``quadsim --help`` say about the design, in one line.
SUMMARY = (
    "linear-quadratic regulator about hover, its gain from quadsim's linearisation, "
    "weights [controller.lqr]"
)
