"""PX4's motor command curve: the thrust a command asks for, and the command for a thrust.

PX4 models each motor's thrust as a function of its normalised command u in [0, 1]
(``THR_MDL_FAC``, "thrust model factor", PX4 parameter reference):

    thrust / thrust at full command = f u² + (1 − f) u,

f = 0 for a thrust linear in the command (PX4's default, and jMAVSim's motors), f = 1 for a
thrust quadratic in it (a rotor speed linear in the command, thrust ∝ speed²). quadsim's rotors
take speeds: a rotor at full command spins at the vehicle's ``max_speed`` and lifts
``thrust_factor × max_speed²``, so the speed of a command is ``max_speed × sqrt(fraction)``.
"""

from __future__ import annotations

import numpy as np


def _factor(factor: float) -> float:
    if not 0.0 <= factor <= 1.0:
        raise ValueError(f"THR_MDL_FAC: {factor:g} must be in [0, 1]")
    return float(factor)


def thrust_fraction(command, factor: float) -> np.ndarray:
    """The fraction of full thrust that a command asks for, f u² + (1 − f) u.

    Parameters
    ----------
    command : array_like
        Normalised motor commands u (0-1); values outside are clipped to [0, 1].
    factor : float
        PX4's ``THR_MDL_FAC`` f, in [0, 1].
    """
    f = _factor(factor)
    u = np.clip(np.asarray(command, dtype=float), 0.0, 1.0)
    return f * u * u + (1.0 - f) * u


def command_for(fraction, factor: float) -> np.ndarray:
    """The command u in [0, 1] whose thrust fraction is ``fraction``: the root of
    f u² + (1 − f) u = fraction in [0, 1] (fractions clipped to [0, 1]).

    The root is taken in the form 2 s / ((1 − f) + sqrt((1 − f)² + 4 f s)), which has no
    cancellation and holds at f = 0 (u = s).
    """
    f = _factor(factor)
    s = np.clip(np.asarray(fraction, dtype=float), 0.0, 1.0)
    linear = 1.0 - f
    root = linear + np.sqrt(linear * linear + 4.0 * f * s)
    return np.divide(2.0 * s, root, out=np.zeros_like(s), where=root > 0.0)
