"""The plant: a rigid body (Euler-angle or quaternion) with rotors, drag, wind
and gyroscopic torque, as derivative functions the integrators advance.

A plant state is the body state followed by the four rotor speeds (layout in
:mod:`quadsim._jit.layout`). Every load beyond the seed's is switched by an option
and, when off, leaves the seed's equations exactly as printed: the seed
presets give the same numbers bit for bit.

The derivative functions share one signature, ``f(x, t, context)``, with
``context`` a :class:`PlantContext` of tuples, so that the compiled loop passes
no arrays (and no reference counts) per step:

command : 8-tuple
    U1..U4 as commanded (N, N m), then the rotor speeds commanded (rad/s).
wind : 3-tuple
    Wind velocity (m/s, Earth frame), sampled at the start of the step and
    held over it like the control inputs.
par, phys : tuple of float
    Vehicle parameters and further physical constants (kernel layouts).
options : tuple of int
    Integer options (layout.OPT_*).
mixer : tuple of tuple of float
    The 4x4 allocation matrix of the frame, row by row.
general : tuple
    A compile-time switch (its length): 0 for the seed's model, whose loads
    are U1..U4 alone, 1 when any option beyond it may be on.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.precision import real
from quadsim.physics.actuators import mix, motor_lag_rates
from quadsim.physics.dynamics import (
    angle_trig,
    euler_body_derivative_loads,
    euler_from_quaternion,
    quaternion_body_derivative_loads,
    quaternion_to_rotation,
    rotation_earth_to_body_trig,
)

#: Semi-implicit Euler: which plant entries are velocity-like (advanced first).
EULER_VELOCITY_MASK = (0, 0, 0, 1, 1, 1, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1)
EULER_POSITION_MASK = (1, 1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0)
QUATERNION_VELOCITY_MASK = (0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1)
QUATERNION_POSITION_MASK = (1, 1, 1, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0)


class PlantStep(NamedTuple):
    """What a plant step needs beyond the state, time, step and held inputs: the
    vehicle, its model and the integration rule (fields as in the module docstring)."""

    par: tuple  #: vehicle parameters, layout.PAR_*
    phys: tuple  #: further physical constants, layout.PHYS_*
    options: tuple  #: integer options, layout.OPT_*
    mixer: tuple  #: the 4x4 allocation matrix, row by row
    #: layout.INTEGRATOR_* code, or its switch tag (see quadsim.engine.kernels.integrate)
    integrator: object
    general: tuple  #: the compile-time switch of the model (see the module docstring)


class PlantContext(NamedTuple):
    """The third argument of every derivative function (see the module docstring)."""

    command: tuple  #: U1..U4 commanded, then the rotor speeds commanded (rad/s)
    wind: tuple  #: wind velocity (m/s, Earth frame), held over the step
    par: tuple  #: vehicle parameters, layout.PAR_*
    phys: tuple  #: further physical constants, layout.PHYS_*
    options: tuple  #: integer options, layout.OPT_*
    mixer: tuple  #: the 4x4 allocation matrix, row by row
    general: tuple  #: the compile-time switch of the model


@njit(cache=True, inline="always")
def plant_context(command, wind, plant):
    """The :class:`PlantContext` of a step with inputs ``command`` and ``wind`` held, for
    the vehicle and model of the :class:`PlantStep` ``plant``."""
    return PlantContext(
        command=command, wind=wind, par=plant.par, phys=plant.phys, options=plant.options,
        mixer=plant.mixer, general=plant.general,
    )  # fmt: skip


@njit(cache=True, inline="always")
def applied_inputs(rotors, command, mixer, actuator):
    """U1..U4 acting on the body: as commanded (ideal actuator) or from the rotor speeds."""
    if actuator == layout.ACTUATOR_IDEAL:
        return command[0], command[1], command[2], command[3]
    return mix(
        mixer,
        (
            rotors[0] * rotors[0],
            rotors[1] * rotors[1],
            rotors[2] * rotors[2],
            rotors[3] * rotors[3],
        ),
    )


@njit(cache=True, inline="always")
def aerodynamic_force(rotation, velocity, wind, phys):
    """Drag in the Earth frame (N) for body-axis linear and quadratic coefficients.

    The air-relative velocity v - wind is resolved on the body axes, each
    component opposed by k_lin v_i + k_quad |v| v_i, and the force turned back
    into the Earth frame.
    """
    rx, ry, rz = velocity[0] - wind[0], velocity[1] - wind[1], velocity[2] - wind[2]
    # Body components: rotation is body -> Earth, so its transpose takes Earth -> body.
    bx = rotation[0][0] * rx + rotation[1][0] * ry + rotation[2][0] * rz
    by = rotation[0][1] * rx + rotation[1][1] * ry + rotation[2][1] * rz
    bz = rotation[0][2] * rx + rotation[1][2] * ry + rotation[2][2] * rz
    speed = math.sqrt(rx * rx + ry * ry + rz * rz)
    fx = -(phys[layout.PHYS_DRAG_LIN] + phys[layout.PHYS_DRAG_QUAD] * speed) * bx
    fy = -(phys[layout.PHYS_DRAG_LIN + 1] + phys[layout.PHYS_DRAG_QUAD + 1] * speed) * by
    fz = -(phys[layout.PHYS_DRAG_LIN + 2] + phys[layout.PHYS_DRAG_QUAD + 2] * speed) * bz
    return (
        rotation[0][0] * fx + rotation[0][1] * fy + rotation[0][2] * fz,
        rotation[1][0] * fx + rotation[1][1] * fy + rotation[1][2] * fz,
        rotation[2][0] * fx + rotation[2][1] * fy + rotation[2][2] * fz,
    )


@njit(cache=True, inline="always")
def rotor_angular_momentum(rotors, mixer, par, phys):
    """Angular momentum of the rotors along body z (kg m^2/s).

    A rotor's reaction torque opposes its spin, so a rotor whose yaw entry in
    the mixer (eq. (6)) is positive spins clockwise seen from above:
    h = -J_R sum_i sign_i w_i with sign_i = M[3, i] / d.
    """
    spin = real(0.0, rotors[0])
    for i in range(layout.N_ROTOR):
        spin += mixer[3][i] * rotors[i]
    return -phys[layout.PHYS_ROTOR_INERTIA] * spin / par[layout.PAR_D]


@njit(cache=True, inline="always")
def drag_acceleration(rotation, velocity, wind, par, phys, enabled):
    """Drag over mass in the Earth frame (m/s^2) in the given wind; zeros if disabled."""
    if not enabled:
        zero = real(0.0, velocity[0])
        return zero, zero, zero
    fx, fy, fz = aerodynamic_force(rotation, velocity, wind, phys)
    inverse_mass = par[layout.PAR_INV_MASS]
    return fx * inverse_mass, fy * inverse_mass, fz * inverse_mass


@njit(cache=True, inline="always")
def damping_torque(rates, phys, enabled):
    """Rotational damping -k omega about the body axes (N m); zeros if disabled."""
    if not enabled:
        zero = real(0.0, rates[0])
        return zero, zero, zero
    return (
        -phys[layout.PHYS_ROT_DAMP] * rates[0],
        -phys[layout.PHYS_ROT_DAMP + 1] * rates[1],
        -phys[layout.PHYS_ROT_DAMP + 2] * rates[2],
    )


@njit(cache=True, inline="always")
def gyroscopic_torque(rates, rotors, mixer, par, phys, enabled):
    """Gyroscopic torque of the spinning rotors on the body (N m); zeros if disabled.

    Euler's equation with the rotors' momentum h e_z carried by the body:
    I w' = tau - w x (I w + h e_z), so the rotors add -w x h e_z = (-q h, p h, 0).
    """
    zero = real(0.0, rates[0])
    if not enabled:
        return zero, zero, zero
    h = rotor_angular_momentum(rotors, mixer, par, phys)
    return -rates[1] * h, rates[0] * h, zero


@compiled_once()
def loads(rotation, velocity, rates, rotors, t, context):
    """Thrust, total body torque, extra acceleration and rotor accelerations.

    Loads that are switched off contribute exact zeros, so with every option
    off the seed's equations are evaluated to the same bits.

    Returns
    -------
    U1 : float
        Thrust along body z (N).
    torque : tuple of float
        Body torque (N m): U2..U4, plus rotational damping and the gyroscopic
        torque of the rotors where enabled.
    acceleration : tuple of float
        Drag over mass, Earth frame (m/s^2); zeros without aerodynamics.
    rotor_rates : tuple of float
        dw_i/dt of the motor lag (rad/s^2); zeros without it.
    """
    # Compiled once for both bodies (and each general tag), and inlined by LLVM.
    inline_in_llvm()
    command, par, phys, options, mixer = (
        context.command, context.par, context.phys, context.options, context.mixer
    )  # fmt: skip
    if len(context.general) == 0:
        # The seed's model: U1..U4 act as commanded; nothing else acts. The extra
        # acceleration is -0.0, which compilers drop from a sum (y + -0.0 is y for every
        # y, including -0.0), where y + 0.0 costs an addition.
        minus_zero, zero = real(-0.0, command[0]), real(0.0, command[0])
        return (command[0], (command[1], command[2], command[3]),
                (minus_zero, minus_zero, minus_zero), (zero, zero, zero, zero))  # fmt: skip
    actuator = options[layout.OPT_ACTUATOR]
    aerodynamics = options[layout.OPT_AERODYNAMICS] != 0
    U1, U2, U3, U4 = applied_inputs(rotors, command, mixer, actuator)
    acceleration = drag_acceleration(rotation, velocity, context.wind, par, phys, aerodynamics)
    damping = damping_torque(rates, phys, aerodynamics)
    gyro = gyroscopic_torque(rates, rotors, mixer, par, phys, options[layout.OPT_GYROSCOPIC] != 0)
    torque = (U2 + damping[0] + gyro[0], U3 + damping[1] + gyro[1], U4 + damping[2] + gyro[2])
    lag = phys[layout.PHYS_MOTOR_TAU] if actuator == layout.ACTUATOR_ROTORS else real(0.0, U1)
    command_speeds = (command[4], command[5], command[6], command[7])
    return U1, torque, acceleration, motor_lag_rates(rotors, command_speeds, lag)


# --- The Euler-angle plant -------------------------------------------------------------


@njit(cache=True)
def euler_plant_derivative(x, t, context):
    """Derivative of the 16-entry Euler-angle plant state (see the module docstring)."""
    trig = angle_trig(x[layout.PHI], x[layout.THETA], x[layout.PSI])
    to_body = rotation_earth_to_body_trig(trig[0], trig[1], trig[2], trig[3], trig[4], trig[5])
    rotation = (
        (to_body[0][0], to_body[1][0], to_body[2][0]),
        (to_body[0][1], to_body[1][1], to_body[2][1]),
        (to_body[0][2], to_body[1][2], to_body[2][2]),
    )
    velocity = (x[layout.VX], x[layout.VY], x[layout.VZ])
    rates = (x[layout.P], x[layout.Q], x[layout.R])
    rotors = euler_rotors(x)
    U1, torque, acceleration, rotor_rates = loads(rotation, velocity, rates, rotors, t, context)
    par = context.par
    return euler_body_derivative_loads(x, trig, U1, torque, acceleration, par) + rotor_rates


@njit(cache=True, inline="always")
def euler_rotors(x):
    """Rotor speeds (rad/s) of an Euler-angle plant state."""
    return x[12], x[13], x[14], x[15]


@njit(cache=True, inline="always")
def euler_with_rotors(x, w):
    """The Euler-angle plant state with its rotor speeds replaced by ``w``."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
            w[0], w[1], w[2], w[3])  # fmt: skip


@njit(cache=True, inline="always")
def euler_observe(x, previous):
    """The 12-entry Euler-angle state of a plant state: its first 12 entries."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11])


@njit(cache=True, inline="always")
def euler_finish_step(x, phys):
    """Check the Euler-angle domain after a step: True if pitch reached the gimbal limit."""
    return x, abs(x[layout.THETA]) >= phys[layout.PHYS_GIMBAL_LIMIT]


# --- The quaternion plant --------------------------------------------------------------


@njit(cache=True)
def quaternion_plant_derivative(x, t, context):
    """Derivative of the 17-entry quaternion plant state (see the module docstring)."""
    rotation = quaternion_to_rotation(
        x[layout.QP_QW], x[layout.QP_QX], x[layout.QP_QY], x[layout.QP_QZ]
    )
    velocity = (x[layout.VX], x[layout.VY], x[layout.VZ])
    rates = (x[layout.QP_P], x[layout.QP_Q], x[layout.QP_R])
    rotors = quaternion_rotors(x)
    U1, torque, acceleration, rotor_rates = loads(rotation, velocity, rates, rotors, t, context)
    par = context.par
    return (
        quaternion_body_derivative_loads(x, rotation, U1, torque, acceleration, par) + rotor_rates
    )


@njit(cache=True, inline="always")
def quaternion_rotors(x):
    """Rotor speeds (rad/s) of a quaternion plant state."""
    return x[13], x[14], x[15], x[16]


@njit(cache=True, inline="always")
def quaternion_with_rotors(x, w):
    """The quaternion plant state with its rotor speeds replaced by ``w``."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12],
            w[0], w[1], w[2], w[3])  # fmt: skip


@njit(cache=True, inline="always")
def unwrap_angle(angle, reference):
    """``angle`` shifted by a multiple of 2 pi to lie within pi of ``reference``."""
    # np.rint rounds half to even like round() but stays a float, so the loop vectorises.
    turn = real(2.0 * math.pi, angle)
    return angle + turn * np.rint((reference - angle) / turn)


@compiled_once(python=True)
def quaternion_observe(x, previous):
    """Euler-angle state of a quaternion plant state, roll and yaw kept continuous with
    ``previous``."""
    inline_in_llvm()
    qw, qx, qy, qz = x[layout.QP_QW], x[layout.QP_QX], x[layout.QP_QY], x[layout.QP_QZ]
    phi, theta, psi = euler_from_quaternion(qw, qx, qy, qz)
    phi = unwrap_angle(phi, previous[layout.PHI])
    psi = unwrap_angle(psi, previous[layout.PSI])
    state = (x[0], x[1], x[2], x[3], x[4], x[5], phi, theta, psi,
             x[layout.QP_P], x[layout.QP_Q], x[layout.QP_R])  # fmt: skip
    return state


@compiled_once(python=True)
def quaternion_finish_step(x, phys):
    """Renormalise the quaternion after a step (integration drifts off the unit sphere)."""
    inline_in_llvm()
    qw, qx, qy, qz = x[layout.QP_QW], x[layout.QP_QX], x[layout.QP_QY], x[layout.QP_QZ]
    scale = real(1.0, qw) / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    normalised = (x[0], x[1], x[2], x[3], x[4], x[5], qw * scale, qx * scale, qy * scale,
                  qz * scale, x[10], x[11], x[12], x[13], x[14], x[15], x[16])  # fmt: skip
    return normalised, False


# --- One name per operation, resolved by the plant's state length --------------------
# The time loop is written once for both plants. numba picks the implementation of
# each operation below from the length of the state tuple while compiling (16: Euler
# angles, 17: quaternion), so no function objects are passed around at run time and
# the compiled loop can be cached on disk. The plain-Python bodies do the same at run
# time, for NUMBA_DISABLE_JIT=1.


def _is_euler(x) -> bool:
    return len(x) == layout.N_EULER_PLANT


def pick_by_body(x, euler_impl, quaternion_impl):
    """At compile time: the implementation for a plant state of numba type ``x``."""
    if isinstance(x, types.UniTuple) and x.count == layout.N_EULER_PLANT:
        return euler_impl
    if isinstance(x, types.UniTuple) and x.count == layout.N_QUATERNION_PLANT:
        return quaternion_impl
    return None


def plant_derivative(x, t, context):
    """Time derivative of a plant state (either body)."""
    if _is_euler(x):
        return euler_plant_derivative(x, t, context)
    return quaternion_plant_derivative(x, t, context)


@overload(plant_derivative, inline="always")
def _plant_derivative(x, t, context):
    return pick_by_body(
        x,
        lambda x, t, context: euler_plant_derivative(x, t, context),
        lambda x, t, context: quaternion_plant_derivative(x, t, context),
    )


def plant_derivative_inlined(x, t, context):
    """:func:`plant_derivative`, inlined into its caller (see below)."""
    return plant_derivative(x, t, context)


# The same functions compiled to be inlined: a loop over vehicles can only be
# vectorised if it calls nothing, while the single flight keeps its one call,
# which stops RK4's four evaluations from bloating its loop. Each is compiled
# once, with the equations' own small functions inlined into it, and LLVM then
# inlines it at every call (quadsim/_jit/llvm_inline.py: far faster to compile than
# numba inlining it at each integrator stage).
def _python_function(function):
    """The Python function under a numba dispatcher (itself when the JIT is disabled)."""
    return getattr(function, "py_func", function)


_euler_derivative_body = njit(cache=True, inline="always")(_python_function(euler_plant_derivative))
_quaternion_derivative_body = njit(cache=True, inline="always")(
    _python_function(quaternion_plant_derivative)
)


@njit(cache=True, error_model="numpy")
def _euler_derivative_inlined(x, t, context):
    inline_in_llvm()
    return _euler_derivative_body(x, t, context)


@njit(cache=True, error_model="numpy")
def _quaternion_derivative_inlined(x, t, context):
    inline_in_llvm()
    return _quaternion_derivative_body(x, t, context)


@overload(plant_derivative_inlined, inline="always")
def _plant_derivative_inlined(x, t, context):
    return pick_by_body(
        x,
        lambda x, t, context: _euler_derivative_inlined(x, t, context),
        lambda x, t, context: _quaternion_derivative_inlined(x, t, context),
    )


def observe(x, previous):
    """The Euler-angle state (12 entries) of a plant state (either body)."""
    return euler_observe(x, previous) if _is_euler(x) else quaternion_observe(x, previous)


@overload(observe, inline="always")
def _observe(x, previous):
    return pick_by_body(
        x,
        lambda x, previous: euler_observe(x, previous),
        lambda x, previous: quaternion_observe(x, previous),
    )


def finish_step(x, phys):
    """Post-step work of a plant state: (state, out_of_domain)."""
    return euler_finish_step(x, phys) if _is_euler(x) else quaternion_finish_step(x, phys)


@overload(finish_step, inline="always")
def _finish_step(x, phys):
    return pick_by_body(
        x,
        lambda x, phys: euler_finish_step(x, phys),
        lambda x, phys: quaternion_finish_step(x, phys),
    )


def rotors_of(x):
    """Rotor speeds (rad/s) of a plant state."""
    return euler_rotors(x) if _is_euler(x) else quaternion_rotors(x)


@overload(rotors_of, inline="always")
def _rotors_of(x):
    return pick_by_body(x, lambda x: euler_rotors(x), lambda x: quaternion_rotors(x))


def with_rotors(x, w):
    """A plant state with its rotor speeds replaced by ``w``."""
    return euler_with_rotors(x, w) if _is_euler(x) else quaternion_with_rotors(x, w)


@overload(with_rotors, inline="always")
def _with_rotors(x, w):
    return pick_by_body(
        x, lambda x, w: euler_with_rotors(x, w), lambda x, w: quaternion_with_rotors(x, w)
    )


def velocity_mask(x):
    """Semi-implicit Euler's velocity-like entries of a plant state (1) and the rest (0)."""
    return EULER_VELOCITY_MASK if _is_euler(x) else QUATERNION_VELOCITY_MASK


@overload(velocity_mask, inline="always")
def _velocity_mask(x):
    return pick_by_body(x, lambda x: EULER_VELOCITY_MASK, lambda x: QUATERNION_VELOCITY_MASK)


def position_mask(x):
    """Semi-implicit Euler's position-like entries of a plant state (1) and the rest (0)."""
    return EULER_POSITION_MASK if _is_euler(x) else QUATERNION_POSITION_MASK


@overload(position_mask, inline="always")
def _position_mask(x):
    return pick_by_body(x, lambda x: EULER_POSITION_MASK, lambda x: QUATERNION_POSITION_MASK)


@njit(cache=True, inline="always")
def _store_plant_quaternion(log, k, column, x):
    for i in range(4):
        log[k, column + i] = x[layout.QP_QW + i]


def store_quaternion(log, k, column, x):
    """Log the quaternion of a quaternion plant state; the Euler plant's is derived later."""
    if not _is_euler(x):
        _store_plant_quaternion(log, k, column, x)


@overload(store_quaternion, inline="always")
def _store_quaternion(log, k, column, x):
    def nothing(log, k, column, x):
        return None

    return pick_by_body(
        x, nothing, lambda log, k, column, x: _store_plant_quaternion(log, k, column, x)
    )
