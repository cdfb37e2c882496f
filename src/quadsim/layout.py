"""Memory layout of the arrays the compiled kernels take, written down once.

Every array that crosses into compiled code is a flat ``float64`` vector whose
entries are addressed by the named indices below. Keeping the layout in one
module lets the single-flight kernel, a future batched kernel (one such vector
per vehicle, stored as structure-of-arrays) and the Python wrappers agree
without passing objects into ``numba``.
"""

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

# --- Vehicle parameters (see :class:`quadsim.params.VehicleParams`) -------------
PAR_MASS, PAR_ARM, PAR_B, PAR_D, PAR_IX, PAR_IY, PAR_IZ, PAR_G = range(8)
N_PARAM = 8
#: VehicleParams field stored at each index.
PARAM_FIELDS = (
    "mass", "arm_length", "thrust_factor", "torque_factor", "Ix", "Iy", "Iz", "g"
)  # fmt: skip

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

# --- Kernel exit status -----------------------------------------------------------
STATUS_OK = 0
#: The state or the control input stopped being finite.
STATUS_NONFINITE = 1
