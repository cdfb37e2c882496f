"""What a log's motor commands ask of the vehicle: the loads U1..U4 of :class:`Actuation`.

A log gives each motor's command u (0-1), not its speed. A rotor at command u lifts
``full_thrust × fraction(u)`` (:func:`quadsim.logs.thrust_curve.thrust_fraction`, PX4's
``THR_MDL_FAC`` curve) and turns the body the other way by ``moment`` (m) times that thrust.
With the rotors at body positions (x_i, y_i) (forward-left) and reaction-torque signs s_i,
the loads are those of the seed's eqs. (3)-(6), written for any geometry
(:func:`quadsim.physics.mixer.mixer_from_geometry`):

    U1 = T Σ f_i,   U2 = T Σ y_i f_i,   U3 = −T Σ x_i f_i,   U4 = T k Σ s_i f_i,

with T the full thrust, k the moment coefficient and f_i the thrust fraction of rotor i.
The model replay flies these loads (:mod:`quadsim.logs.model_replay`); the identification
fits T, the curve, k over Iz and the moments of inertia from them
(:mod:`quadsim.logs.identify`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.logs.thrust_curve import thrust_fraction
from quadsim.physics.mixer import rotor_positions
from quadsim.physics.vehicles import Vehicle


@dataclass(frozen=True)
class Actuation:
    """How a log's four motor commands load the vehicle.

    Attributes
    ----------
    full_thrust : float
        One rotor's thrust at full command (N): the vehicle's ``thrust_factor × max_speed²``.
    curve : float
        PX4's ``THR_MDL_FAC`` (0 linear, 1 quadratic).
    rotors : numpy.ndarray
        (4, 3): each motor's body x, y (m, forward-left) and reaction-torque sign, in the log's
        motor order (:func:`quadsim.logs.logged_flight.rotor_geometry`).
    moment : float
        Reaction torque per thrust (m): the vehicle's ``torque_factor / thrust_factor``.
    """

    full_thrust: float
    curve: float
    rotors: np.ndarray
    moment: float

    @classmethod
    def of_vehicle(cls, vehicle: Vehicle, rotors: np.ndarray, curve: float) -> Actuation:
        """The actuation of a library vehicle's rotors in the log's motor order: their curve
        the vehicle's ``actuator.thrust_curve`` where it gives one, else ``curve`` (the log's
        ``THR_MDL_FAC``, what the autopilot assumes).

        The lever arms are the vehicle's (its frame and arm length); of the log's rotors
        (``rotors``, :func:`quadsim.logs.logged_flight.rotor_geometry`) only their directions
        from the centre, which name the vehicle's rotor each motor drives, and their spin
        are taken: the positions a PX4 log gives are the autopilot's configuration, which
        need not be the aircraft's (jMAVSim's iris flies on arms of 0.165 m under PX4's
        allocation of a larger, uneven frame; docs/flight-logs.md).

        Raises
        ------
        ValueError
            If the log's rotors do not point to four different rotors of the vehicle.
        """
        params = vehicle.params
        max_speed = vehicle.number("actuator", "max_speed")
        rotors = np.asarray(rotors, dtype=float)
        own = rotor_positions(vehicle.frame, params.arm_length)
        bearing = np.arctan2(rotors[:, 1], rotors[:, 0])[:, None] - np.arctan2(own[:, 1], own[:, 0])
        nearest = np.argmin(np.abs(np.angle(np.exp(1j * bearing))), axis=1)
        if len(set(nearest.tolist())) != 4:
            raise ValueError(
                f"the log's rotors do not match the four rotors of the {vehicle.frame!r} frame "
                f"of vehicle {vehicle.name!r}"
            )
        return cls(
            full_thrust=params.thrust_factor * max_speed**2,
            curve=curve
            if (own_curve := vehicle.number("actuator", "thrust_curve")) is None
            else own_curve,
            rotors=np.column_stack([own[nearest], rotors[:, 2]]),
            moment=params.torque_factor / params.thrust_factor,
        )

    def lever_arms(self) -> np.ndarray:
        """(4, 4): row j maps the four thrusts (N) to U_{j+1}; the U1..U4 rows of the loads."""
        x, y, sign = self.rotors.T
        return np.array([np.ones(4), y, -x, self.moment * sign])

    def loads(self, fractions: np.ndarray) -> np.ndarray:
        """(n, 4) U1 (N), U2..U4 (N m) of the rotors' thrust fractions (n, 4)."""
        return self.full_thrust * np.asarray(fractions) @ self.lever_arms().T

    def fractions(self, motors: np.ndarray) -> np.ndarray:
        """(n, 4) the thrust fractions of the first four motors' commands (n, >= 4)."""
        return thrust_fraction(np.asarray(motors)[:, :4], self.curve)
