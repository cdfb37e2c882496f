"""Checks of user input at the library's boundary, with messages naming the key."""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Real


def require_float(name: str, value: object, *, positive: bool = False, nonnegative: bool = False):
    """Return ``value`` as a finite float, or raise ``ValueError`` naming ``name``.

    Parameters
    ----------
    name : str
        How the value is called where the user gave it (``"VehicleParams.mass"``, ``"dt"``).
    value : object
        The value given. Booleans are refused although Python counts them as numbers.
    positive, nonnegative : bool
        Also require ``value > 0`` or ``value >= 0``.
    """
    # The exact types first: a sweep checks hundreds of numbers per flight, and
    # isinstance against the abstract Real costs several times this test.
    if type(value) not in (float, int) and (isinstance(value, bool) or not isinstance(value, Real)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and number <= 0.0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    if nonnegative and number < 0.0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return number


def require_floats(name: str, values: object, labels: Sequence[str]) -> tuple[float, ...]:
    """Return ``values`` as a tuple of finite floats, one per label, or raise ``ValueError``.

    The message names the entry, e.g. ``initial_state.phi``.
    """
    if type(values) not in (tuple, list) and (
        isinstance(values, str) or not isinstance(values, Sequence | tuple)
    ):
        try:
            values = tuple(values)  # numpy arrays and other iterables
        except TypeError:
            raise ValueError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if len(values) != len(labels):
        raise ValueError(
            f"{name} must have {len(labels)} entries ({', '.join(labels)}), got {len(values)}"
        )
    # The entry's name is formatted only for an entry that is not a finite float.
    return tuple(
        value
        if type(value) is float and math.isfinite(value)
        else require_float(f"{name}.{label}", value)
        for label, value in zip(labels, values, strict=True)
    )


def require_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``choices``, or raise ``ValueError`` listing them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def require_limit(name: str, value: object) -> float:
    """A finite number or +-infinity (an output limit that does not limit), as a float."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if math.isnan(float(value)):
        raise ValueError(f"{name} must not be NaN")
    return float(value)
