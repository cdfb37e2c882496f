"""Memory layout of the arrays the compiled kernels take, written down once.

Every array that crosses into compiled code is a flat ``float64`` vector whose
entries are addressed by the named indices below. Keeping the layout in one
module lets the single-flight kernel, a future batched kernel (one such vector
per vehicle, stored as structure-of-arrays) and the Python wrappers agree
without passing objects into ``numba``.
"""

from quadsim._jit.status import Status

# --- Rigid-body state with Euler angles (seed eqs. (16), (19), (24)) -------------
#: Position in the Earth frame (m).
X, Y, Z = 0, 1, 2
#: Velocity in the Earth frame (m/s).
VX, VY, VZ = 3, 4, 5
#: Euler angles, yaw-pitch-roll order, eq. (12) (rad).
PHI, THETA, PSI = 6, 7, 8
#: Body angular rates, eq. (17) (rad/s).
P, Q, R = 9, 10, 11
N_STATE = 12
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")

# --- Plant state: the rigid body, then the rotor speeds ------------------------
#: The Euler-angle plant integrates the 12 body states above and then four rotor
#: speeds (rad/s); the rotor slots only move under a motor lag.
EULER_ROTOR_0 = 12
N_EULER_PLANT = 16
#: The quaternion plant: x, y, z, vx, vy, vz, then the unit quaternion
#: (qw, qx, qy, qz), scalar first, rotating body-frame vectors into the Earth
#: frame, then the body rates p, q, r and four rotor speeds.
QP_QW, QP_QX, QP_QY, QP_QZ = 6, 7, 8, 9
QP_P, QP_Q, QP_R = 10, 11, 12
QUATERNION_ROTOR_0 = 13
N_QUATERNION_PLANT = 17
N_ROTOR = 4

# --- Control inputs, eqs. (3)-(6) ----------------------------------------------
#: Total thrust U1 (N) and body torques U2, U3, U4 (N m).
U1, U2, U3, U4 = 0, 1, 2, 3
N_INPUT = 4
INPUT_NAMES = ("U1", "U2", "U3", "U4")

# --- Setpoints of the seed's four PD loops --------------------------------------
#: Altitude (m), roll, pitch and yaw (rad).
SP_Z, SP_PHI, SP_THETA, SP_PSI = 0, 1, 2, 3
N_SETPOINT = 4
SETPOINT_NAMES = ("z_des", "phi_des", "theta_des", "psi_des")
#: Channel names of the seed's four loops, in setpoint order.
CHANNELS = ("altitude", "roll", "pitch", "yaw")
#: State index each channel controls, aligned with :data:`CHANNELS`.
CHANNEL_STATE_INDEX = (Z, PHI, THETA, PSI)

# --- Vehicle parameters (see :class:`quadsim.physics.params.VehicleParams`) -------------
PAR_MASS, PAR_ARM, PAR_B, PAR_D, PAR_IX, PAR_IY, PAR_IZ, PAR_G = range(8)
#: VehicleParams field stored at each index.
PARAM_FIELDS = (
    "mass", "arm_length", "thrust_factor", "torque_factor", "Ix", "Iy", "Iz", "g"
)  # fmt: skip
#: Then 1/m and 1/Ix, 1/Iy, 1/Iz, computed once per flight: the equations of
#: motion multiply by them, since a division costs several multiplications.
PAR_INV_MASS, PAR_INV_IX, PAR_INV_IY, PAR_INV_IZ = range(8, 12)
N_PARAM = 12

# --- PD gains, Table 2: proportional then derivative, per channel ----------------
KP_Z, KP_PHI, KP_THETA, KP_PSI, KD_Z, KD_PHI, KD_THETA, KD_PSI = range(8)
N_GAIN = 8
#: PDGains field stored at each index.
GAIN_FIELDS = (
    "kp_z", "kp_phi", "kp_theta", "kp_psi", "kd_z", "kd_phi", "kd_theta", "kd_psi"
)  # fmt: skip

# --- Altitude thrust laws ---------------------------------------------------------
#: Eq. (25) as printed: the PD output is a force, U1 = (Kp e + m g - Kd z') / (c c).
THRUST_LAW_FORCE = 0
#: The author's script: the PD output is an acceleration, U1 = m (g + Kp e - Kd z') / (c c).
THRUST_LAW_ACCELERATION = 1

# --- Integer options of the compiled loop (an int64 array, these indices) --------
OPT_INTEGRATOR, OPT_CONTROLLER, OPT_THRUST_LAW, OPT_CONTROL_DECIMATION = 0, 1, 2, 3
OPT_ACTUATOR, OPT_OPEN_LOOP_KIND, OPT_AERODYNAMICS, OPT_GYROSCOPIC = 4, 5, 6, 7
OPT_TURBULENCE, OPT_SENSORS, OPT_TURBULENCE_SEED, OPT_SENSOR_SEED = 8, 9, 10, 11
OPT_GROUND = 12  #: 1: the ground plane at z = 0 (quadsim.physics.ground)
OPT_TRACKING = 13  #: 1: the controller follows the reference trajectory (its record says)
N_OPTION = 14

#: Integrators (OPT_INTEGRATOR).
INTEGRATOR_EULER, INTEGRATOR_SEMI_IMPLICIT, INTEGRATOR_RK4 = 0, 1, 2
#: Controllers (OPT_CONTROLLER): open loop from a table, the seed's PD, a PID per
#: channel, cascaded position control, the geometric SE(3) tracking controller, the
#: LQR about hover. What each one is (tracking or not, ...) is its record in
#: quadsim.control.registry, not its number.
CONTROLLER_NONE, CONTROLLER_SEED_PD, CONTROLLER_PID = 0, 1, 2
CONTROLLER_CASCADE, CONTROLLER_GEOMETRIC, CONTROLLER_LQR = 3, 4, 5
#: Every controller registered by a user (quadsim.control.register): the loop calls the
#: flight's law (FlightTables.law) through its function pointer.
CONTROLLER_LAW = 6
#: Actuators (OPT_ACTUATOR): the seed's ideal one applies U1..U4 as commanded;
#: rotors allocate them to speed-limited, optionally lagging rotors.
ACTUATOR_IDEAL, ACTUATOR_ROTORS = 0, 1
#: What an open-loop table holds (OPT_OPEN_LOOP_KIND): U1..U4, rotor speeds, U1 and body
#: rates, or U1 and Euler angles.
OPEN_LOOP_INPUTS, OPEN_LOOP_ROTOR_SPEEDS, OPEN_LOOP_THRUST_RATES, OPEN_LOOP_ATTITUDE_THRUST = (
    0,
    1,
    2,
    3,
)

# --- Physical constants beyond Table 1 (a float64 array, these indices) ----------
PHYS_ROTOR_INERTIA = 0  #: J_R (kg m^2)
PHYS_DRAG_LIN = 1  #: 3 entries: linear drag per body axis (N s/m)
PHYS_DRAG_QUAD = 4  #: 3 entries: quadratic drag per body axis (N s^2/m^2)
PHYS_ROT_DAMP = 7  #: 3 entries: rotational damping about p, q, r (N m s/rad)
PHYS_MOTOR_TAU = 10  #: first-order motor time constant (s); 0 = no lag
PHYS_MOTOR_MIN = 11  #: minimum rotor speed (rad/s)
PHYS_MOTOR_MAX = 12  #: maximum rotor speed (rad/s)
PHYS_GIMBAL_LIMIT = 13  #: |theta| (rad) at which the Euler-angle body stops
PHYS_TOUCHDOWN_SPEED = 14  #: highest descent speed of a landing (m/s); faster crashes
PHYS_GROUND_FRICTION = 15  #: Coulomb friction coefficient of the ground (-)
N_PHYS = 16

# --- Controller parameters beyond Table 2 (a float64 array, these indices) ----------
#: The mass the controllers assume (kg); the vehicle's unless a mismatch is studied.
CTRL_MASS = 0
#: Start of the flying controller's own block: its declared parameters
#: (quadsim._util.declare.block_of of its configuration; quadsim.control.config), then
#: what its packer adds. Only the flying controller's block is packed.
CTRL_BLOCK = 1
#: Room for the largest block (the LQR's gain, 48; a user's controller may use it all).
N_CTRL = 64
#: PID anti-windup modes (the code of PIDChannel.anti_windup).
ANTI_WINDUP_NONE, ANTI_WINDUP_CLAMPING, ANTI_WINDUP_BACK_CALCULATION = 0, 1, 2
#: Memory a controller keeps between samples (integrals, filtered derivatives).
N_CONTROLLER_STATE = 8

# --- Reference trajectory table for tracking controllers (n, these columns) -------
REF_POSITION, REF_VELOCITY, REF_ACCELERATION, REF_YAW = 0, 3, 6, 9
N_REFERENCE = 10

# --- Columns of the per-sample log the kernel fills --------------------------------
#: 0-11: the state in Euler-angle form (STATE_NAMES), derived for the quaternion body.
LOG_QUATERNION = 12  #: 4 columns: qw, qx, qy, qz
LOG_U = 16  #: 4 columns: U1..U4 as the controller commanded them
LOG_U_APPLIED = 20  #: 4 columns: U1..U4 the rotors actually produced
LOG_W_SQ = 24  #: 4 columns: w_i^2 = (M^-1 U)_i requested by the controller
LOG_W = 28  #: 4 columns: rotor speeds (rad/s); ideal actuator: sign(w^2) sqrt(|w^2|)
LOG_WIND = 32  #: 3 columns: wind velocity, Earth frame (m/s)
LOG_SATURATED = 35  #: 1 where the allocation had to cut the request, else 0
N_LOG = 36

# --- Kernel exit status -----------------------------------------------------------
# The codes of quadsim._jit.status.Status (declared there with their names and messages),
# as plain ints so that the kernels' types do not change. After a touchdown (LANDED,
# CRASHED) the loop's FlightEnd gives its time and speed.
STATUS_OK = int(Status.SUCCESS)
STATUS_NONFINITE = int(Status.NONFINITE)
STATUS_GIMBAL_LOCK = int(Status.GIMBAL_LOCK)
STATUS_LANDED = int(Status.LANDED)
STATUS_CRASHED = int(Status.CRASHED)

# --- Batched flights: per-vehicle setpoints and metric accumulators ---------------
#: Columns of the (N, N_STEP) step table: the four setpoints after the step (z in m;
#: phi, theta, psi in rad). The step's sample is the batch's (one per group).
STEP_AMPLITUDE = 0
N_STEP = 4
#: Rows per channel (z, phi, theta, psi) of the (N_ACCUMULATOR, N) metric accumulators
#: (quadsim.engine.accumulators): first what the step sample fixes, with y0 the value at
#: the step and D = setpoint - y0 ...
ACC_OFFSET = 0  #: -sign(D) y0, so that sign(D) (y - y0) is one fma
ACC_SIGN = 1  #: sign(D)
ACC_SIZE = 2  #: |D|
ACC_LEVEL = 3  #: 3 rows: |D| times the lower and upper rise limits and the reached fraction
ACC_BAND = 6  #: |D| times the settling band
ACC_CONSTANTS = 7
#: ... then what every sample updates.
ACC_BEFORE = 7  #: 3 rows: samples from the step on whose peak was below each ACC_LEVEL
ACC_LAST_OUTSIDE = 10  #: last sample outside the settling band (-1: none)
ACC_PEAK = 11  #: largest excursion toward the setpoint, sign(D) (y - y0)
ACC_LAST_VALUE = 12  #: value at the last valid sample
ACC_CHANNEL_SIZE = 13
ACC_RUNNING = ACC_CHANNEL_SIZE - ACC_CONSTANTS
#: After the four channel blocks: sum of squared and largest position error (tracking).
ACC_POSITION_SQ = 4 * ACC_CHANNEL_SIZE
ACC_POSITION_MAX = ACC_POSITION_SQ + 1
N_ACCUMULATOR = ACC_POSITION_MAX + 1
