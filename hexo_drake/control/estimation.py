"""Nonlinear state estimation on the exoskeleton: an unscented Kalman filter (UKF) of the standing human +
device from the device's own sensors (:mod:`hexo_drake.models.sensors`), for the model-based assistance
(:mod:`hexo_drake.control.assistance`) of seed human_exoskeleton_multibody_balance Fig. 1 C-D.

Model: the reduced sagittal chain (:mod:`hexo_drake.models.reduced`, the seed's Eq. 1 with rigid cuffs, the
legs as one and the feet fixed). State (10):

    x = [s (3: ankle, knee, hip), ṡ (3), τ_h (3: the human's net joint torques, both legs), b_g (gyro bias)],

- process: M(s) s̈ + h(s, ṡ) = τ_exo + τ_h over one period (two semi-implicit Euler substeps), with τ_exo the
  device's own commanded torques (input ``exo_command``, summed over the legs); the human's torque is unknown
  to the device (neither knows the other's actions), so it is a random-walk state; b_g a random walk too;
- measurement (9): each leg's encoders read s; the gyro φ̇_HAT + b_g; the accelerometer the specific force at
  the IMU in the pelvis frame, which needs s̈ and so the whole forward dynamics — the nonlinear part.

Why a UKF: the accelerometer's measurement function runs through M(s)⁻¹, whose Jacobian an EKF would need
every update (Drake's autodiff ``Linearize`` of a plant at 100 Hz costs more than the plant step); the UKF
needs none and is second-order accurate through the large angles of a near-fall. It is Wan & van der Merwe
2000's additive-noise form (α = 1, β = 2, κ = 0), written here: filterpy, the one maintained-looking Python
UKF, evaluates its sigma points one Python call at a time and has had no release since 2018. The 2n + 1 = 21
sigma points go through the closed-form chain (two process substeps, then the measurement) on the chain's
lumped constants — the equations of :mod:`hexo_drake.models.reduced` written out for one state — and the whole
update (sigma points, means, gain) is one numba-compiled kernel, :func:`_ukf_step`, so that no numpy call is
made per sigma point; the numpy chain stays the reference (``tests/test_estimation.py`` checks the kernels
against it). An update costs about a twentieth of the batched numpy chain's (side by side: 0.11 against
2.1 ms on a loaded machine whose plant step took 1.1 ms; ``benchmarks/bench_balance.py`` reports it against the
plant step). Numba compiles it on first use (43 s at load average 7 on 2 cores) and caches it on disk.

The LeafSystem holds mean and covariance as discrete state (10 + 100), updated every ``period_s`` at
``offset_s`` (predict over the period under the command then applied, then correct with the sample just
taken); output ``estimate`` (10) is the mean. Timing: the update must come after the sensors' sample and
before the controller's tick (in the balance study the sensors sample 2 ms before the tick and the filter runs
1 ms before it), so that the estimate the controller reads is of the state 2 ms earlier. At the same instant
as the sample (offset 0 for both, as it once was) Drake evaluates both updates from the state before them:
the filter then fused the previous period's sample as current and the controller read the result one period
later, an estimate 1.5-2 samples old (``tests/test_estimation.py``'s translation test).
"""

import dataclasses

import numpy as np
from numba import njit
from pydrake.systems.framework import BasicVector, LeafSystem

from hexo_drake.errors import HexoInputError, require_positive
from hexo_drake.models.reduced import CHAIN_JOINTS, SagittalChain
from hexo_drake.models.seated_knee import STANDARD_GRAVITY
from hexo_drake.models.sensors import MEASUREMENT_SIZE, NUM_ENCODERS, ExoSensorParameters
from hexo_drake.mtg import JOINTS

STATE_SIZE = 10


def legs_to_chain() -> np.ndarray:
    """E (3 × 6): chain joint (ankle, knee, hip) torque = the sum over both legs of the joint's torques."""
    E = np.zeros((3, len(JOINTS)))
    for k, joint in enumerate(CHAIN_JOINTS):
        for side in ("r", "l"):
            E[k, JOINTS.index(f"{joint}_{side}")] = 1.0
    return E


@dataclasses.dataclass(frozen=True)
class UkfParameters:
    """Tuning (all ASSUMED, set on the noisy standing trial of ``tests/test_estimation.py``):

    - ``period_s`` 0.01: the sensors' 100 Hz;
    - ``acceleration_noise_rad_per_s2`` 2: unmodelled joint accelerations (cuff and contact compliance, the
      platform's acceleration seen in the foot frame), white;
    - ``human_torque_rate_Nm_per_s`` 400: how fast the human's torque may change (random-walk intensity,
      N·m/√s: a 100 N·m change in ≈ 60 ms is within reach);
    - ``gyro_bias_rate_rad_per_s2`` 1e-4: bias drift;
    - ``accelerometer_model_error_m_per_s2`` 0.3: the reduced model's error at the IMU (compliant cuffs,
      contact, the platform's own acceleration), added to the sensor noise;
    - initial standard deviations: 0.05 rad, 0.2 rad/s, 30 N·m, 0.02 rad/s.
    """

    period_s: float = 0.01
    acceleration_noise_rad_per_s2: float = 2.0
    human_torque_rate_Nm_per_s: float = 400.0
    gyro_bias_rate_rad_per_s2: float = 1e-4
    accelerometer_model_error_m_per_s2: float = 0.3
    initial_angle_sd_rad: float = 0.05
    initial_rate_sd_rad_per_s: float = 0.2
    initial_torque_sd_Nm: float = 30.0
    initial_bias_sd_rad_per_s: float = 0.02

    def __post_init__(self):
        require_positive(self, "ukf")


def noise_covariances(parameters: UkfParameters, sensors: ExoSensorParameters) -> tuple[np.ndarray, ...]:
    """(Q, R, P0) from the tuning and the sensors' noise (R: the sensors' variances; the accelerometer's
    plus the model error; encoders get a floor of 1e-5 rad for the legs' cuff-compliant differences)."""
    T = parameters.period_s
    Q = np.diag(np.r_[np.full(3, (0.5 * parameters.acceleration_noise_rad_per_s2 * T**2) ** 2),
                      np.full(3, (parameters.acceleration_noise_rad_per_s2 * T) ** 2),
                      np.full(3, parameters.human_torque_rate_Nm_per_s**2 * T),
                      parameters.gyro_bias_rate_rad_per_s2**2 * T])
    rms = sensors.noise_rms
    R = np.diag(np.r_[np.maximum(rms[:NUM_ENCODERS], 1e-5) ** 2, max(rms[NUM_ENCODERS], 1e-4) ** 2,
                      rms[NUM_ENCODERS + 1:] ** 2 + parameters.accelerometer_model_error_m_per_s2**2])
    P0 = np.diag(np.r_[np.full(3, parameters.initial_angle_sd_rad**2),
                       np.full(3, parameters.initial_rate_sd_rad_per_s**2),
                       np.full(3, parameters.initial_torque_sd_Nm**2), parameters.initial_bias_sd_rad_per_s**2])
    return Q, R, P0


def _check_covariance(name: str, matrix: np.ndarray, size: int) -> np.ndarray:
    matrix = np.asarray(matrix, float)
    if matrix.shape != (size, size):
        raise HexoInputError(f"ukf: {name} must be {size} × {size}, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)) or not np.allclose(matrix, matrix.T, rtol=1e-12, atol=1e-15):
        raise HexoInputError(f"ukf: {name} must be finite and symmetric")
    smallest = float(np.linalg.eigvalsh(matrix).min())
    if not smallest > 0:
        raise HexoInputError(f"ukf: {name} must be positive definite (smallest eigenvalue {smallest:.3g})")
    return matrix


@njit(cache=True)
def _chain_acceleration(s, sdot, tau, P, Q, mu, inertia, reflected, viscous):
    """s̈ (a tuple of 3) of the reduced chain (:meth:`SagittalChain.acceleration`) at one state (s, ṡ each a
    tuple of 3) under the joint torques ``tau`` (3): φ = T s with T = −tril(1), M(s) s̈ = τ − bias(s, ṡ)."""
    phi = (-s[0], -(s[0] + s[1]), -(s[0] + s[1] + s[2]))
    phidot = (-sdot[0], -(sdot[0] + sdot[1]), -(sdot[0] + sdot[1] + sdot[2]))
    # M_abs (symmetric) and the absolute generalised forces g = c + ∂V/∂φ
    m00, m11, m22 = P[0, 0] + inertia[0], P[1, 1] + inertia[1], P[2, 2] + inertia[2]
    c01, s01 = np.cos(phi[1] - phi[0]), np.sin(phi[1] - phi[0])
    c02, s02 = np.cos(phi[2] - phi[0]), np.sin(phi[2] - phi[0])
    c12, s12 = np.cos(phi[2] - phi[1]), np.sin(phi[2] - phi[1])
    m01 = c01 * P[0, 1] + s01 * Q[0, 1]
    m02 = c02 * P[0, 2] + s02 * Q[0, 2]
    m12 = c12 * P[1, 2] + s12 * Q[1, 2]
    w0, w1, w2 = phidot[0] ** 2, phidot[1] ** 2, phidot[2] ** 2
    # M'_ij = −sin(φ_j − φ_i) P_ij + cos(φ_j − φ_i) Q_ij (diagonal: Q_ii)
    g0 = Q[0, 0] * w0 + (-s01 * P[0, 1] + c01 * Q[0, 1]) * w1 + (-s02 * P[0, 2] + c02 * Q[0, 2]) * w2
    g1 = (s01 * P[1, 0] + c01 * Q[1, 0]) * w0 + Q[1, 1] * w1 + (-s12 * P[1, 2] + c12 * Q[1, 2]) * w2
    g2 = (s02 * P[2, 0] + c02 * Q[2, 0]) * w0 + (s12 * P[2, 1] + c12 * Q[2, 1]) * w1 + Q[2, 2] * w2
    g0 += STANDARD_GRAVITY * (mu[0, 0] * np.cos(phi[0]) - mu[0, 1] * np.sin(phi[0]))
    g1 += STANDARD_GRAVITY * (mu[1, 0] * np.cos(phi[1]) - mu[1, 1] * np.sin(phi[1]))
    g2 += STANDARD_GRAVITY * (mu[2, 0] * np.cos(phi[2]) - mu[2, 1] * np.sin(phi[2]))
    # M = Tᵀ M_abs T + 2 N²J I and Tᵀ g: with T = −tril(1), sums over the indices at or after each one
    a22 = m22
    a12 = m12 + m22
    a11 = m11 + 2 * m12 + m22
    a02 = m02 + m12 + m22
    a01 = m01 + m02 + m11 + 2 * m12 + m22
    a00 = m00 + 2 * (m01 + m02 + m12) + m11 + m22
    a00, a11, a22 = a00 + 2 * reflected, a11 + 2 * reflected, a22 + 2 * reflected
    r0 = tau[0] - 2 * viscous * sdot[0] + g0 + g1 + g2
    r1 = tau[1] - 2 * viscous * sdot[1] + g1 + g2
    r2 = tau[2] - 2 * viscous * sdot[2] + g2
    # M is symmetric positive definite: its Cholesky factor, written out
    l00 = np.sqrt(a00)
    l10, l20 = a01 / l00, a02 / l00
    l11 = np.sqrt(a11 - l10 * l10)
    l21 = (a12 - l20 * l10) / l11
    l22 = np.sqrt(a22 - l20 * l20 - l21 * l21)
    y0 = r0 / l00
    y1 = (r1 - l10 * y0) / l11
    y2 = (r2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    return (y0 - l10 * x1 - l20 * x2) / l00, x1, x2


@njit(cache=True)
def _chain_imu(s, sdot, sddot, links):
    """(φ̇_HAT, specific force in the pelvis frame x, z) at the IMU (:meth:`SagittalChain.imu`) at one state
    (tuples of 3); ``links`` (3 × 2): ankle → knee, knee → hip, hip → IMU."""
    phi = (-s[0], -(s[0] + s[1]), -(s[0] + s[1] + s[2]))
    phidot = (-sdot[0], -(sdot[0] + sdot[1]), -(sdot[0] + sdot[1] + sdot[2]))
    phiddot = (-sddot[0], -(sddot[0] + sddot[1]), -(sddot[0] + sddot[1] + sddot[2]))
    ax, az = 0.0, STANDARD_GRAVITY
    for i in range(3):
        c, sn = np.cos(phi[i]), np.sin(phi[i])
        rx, rz = c * links[i, 0] - sn * links[i, 1], sn * links[i, 0] + c * links[i, 1]
        ax += -rz * phiddot[i] - rx * phidot[i] ** 2
        az += rx * phiddot[i] - rz * phidot[i] ** 2
    c, sn = np.cos(phi[2]), np.sin(phi[2])
    return phidot[2], c * ax + sn * az, -sn * ax + c * az


@njit(cache=True)
def _propagate(x, out, tau_exo, period, P, Q, mu, inertia, reflected, viscous):
    """The process model (module doc) on one state ``x`` over one period, into ``out`` (may be ``x``): two
    semi-implicit Euler substeps."""
    s, sdot = (x[0], x[1], x[2]), (x[3], x[4], x[5])
    tau = (tau_exo[0] + x[6], tau_exo[1] + x[7], tau_exo[2] + x[8])
    h = period / 2
    for _ in range(2):
        a = _chain_acceleration(s, sdot, tau, P, Q, mu, inertia, reflected, viscous)
        sdot = (sdot[0] + h * a[0], sdot[1] + h * a[1], sdot[2] + h * a[2])
        s = (s[0] + h * sdot[0], s[1] + h * sdot[1], s[2] + h * sdot[2])
    out[:] = x
    out[0], out[1], out[2], out[3], out[4], out[5] = s[0], s[1], s[2], sdot[0], sdot[1], sdot[2]


@njit(cache=True)
def _observe(x, out, tau_exo, P, Q, mu, inertia, reflected, viscous, links):
    """The measurement model (module doc) on one state, into ``out``: encoders (hip, knee, ankle) of each leg,
    gyro, accelerometer."""
    s, sdot = (x[0], x[1], x[2]), (x[3], x[4], x[5])
    tau = (tau_exo[0] + x[6], tau_exo[1] + x[7], tau_exo[2] + x[8])
    sddot = _chain_acceleration(s, sdot, tau, P, Q, mu, inertia, reflected, viscous)
    rate, fx, fz = _chain_imu(s, sdot, sddot, links)
    out[0], out[1], out[2], out[3], out[4], out[5] = s[2], s[1], s[0], s[2], s[1], s[0]
    out[6], out[7], out[8] = rate + x[9], fx, fz


@njit(cache=True)
def _propagate_all(X, tau_exo, period, P, Q, mu, inertia, reflected, viscous):
    """:func:`_propagate` on every sigma point (rows of ``X``), in place."""
    for k in range(X.shape[0]):
        _propagate(X[k], X[k], tau_exo, period, P, Q, mu, inertia, reflected, viscous)


@njit(cache=True)
def _observe_all(X, Z, tau_exo, P, Q, mu, inertia, reflected, viscous, links):
    """:func:`_observe` of every sigma point (rows of ``X``) into the rows of ``Z``."""
    for k in range(X.shape[0]):
        _observe(X[k], Z[k], tau_exo, P, Q, mu, inertia, reflected, viscous, links)


@njit(cache=True)
def _sigma_points(mean, covariance):
    """mean and mean ± the columns of √(n P) (Cholesky; clipped to positive semi-definite by an
    eigendecomposition when round-off in a diverging, falling trial has made P indefinite)."""
    n = mean.size
    A = n * (covariance + covariance.T) / 2
    L = np.zeros((n, n))
    definite = True
    for j in range(n):
        d = A[j, j] - np.sum(L[j, :j] ** 2)
        if not d > 0:
            definite = False
            break
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            L[i, j] = (A[i, j] - np.sum(L[i, :j] * L[j, :j])) / L[j, j]
    if not definite:
        w, V = np.linalg.eigh(A)
        L = V * np.sqrt(np.maximum(w, n * 1e-12))
    X = np.empty((2 * n + 1, n))
    X[0] = mean
    for k in range(n):
        X[1 + k] = mean + L[:, k]
        X[1 + n + k] = mean - L[:, k]
    return X


@njit(cache=True)
def _ukf_step(mean, covariance, measurement, tau_exo, period, Q_noise, R_noise, weights_mean, weights_cov,
              P, Q, mu, inertia, reflected, viscous, links):
    """One predict + update (:meth:`UnscentedKalmanFilter.step`)."""
    X = _sigma_points(mean, covariance)
    count = X.shape[0]
    _propagate_all(X, tau_exo, period, P, Q, mu, inertia, reflected, viscous)
    mean = weights_mean @ X
    D = X - mean
    covariance = (weights_cov[:, None] * D).T @ D + Q_noise
    X = _sigma_points(mean, covariance)
    Z = np.empty((count, R_noise.shape[0]))
    _observe_all(X, Z, tau_exo, P, Q, mu, inertia, reflected, viscous, links)
    z = weights_mean @ Z
    DZ = Z - z
    S = (weights_cov[:, None] * DZ).T @ DZ + R_noise
    cross = (weights_cov[:, None] * (X - mean)).T @ DZ
    gain = np.linalg.solve(S, cross.T).T
    mean = mean + gain @ (measurement - z)
    covariance = covariance - gain @ S @ gain.T
    return mean, (covariance + covariance.T) / 2


class UnscentedKalmanFilter(LeafSystem):
    """The UKF (module doc). Inputs ``measurement`` (9) and ``exo_command`` (6, N·m, order
    :data:`hexo_drake.mtg.JOINTS`, the exoskeleton's joints without their ``exo_`` prefix); output
    ``estimate`` (10). ``Q``, ``R``, ``P0`` must be symmetric positive
    definite (:class:`HexoInputError` otherwise); ``x0`` is the initial mean; ``offset_s`` (in [0, ``period_s``))
    the periodic update's offset (module doc: after the sample, before the controller's tick)."""

    def __init__(self, chain: SagittalChain, period_s: float, Q: np.ndarray, R: np.ndarray, P0: np.ndarray,
                 x0: np.ndarray, offset_s: float = 0.0):
        super().__init__()
        if not period_s > 0:
            raise HexoInputError(f"ukf: period_s must be > 0, got {period_s}")
        if not 0 <= offset_s < period_s:
            raise HexoInputError(f"ukf: offset_s must be in [0, period_s), got {offset_s}")
        self.chain, self.period_s = chain, period_s
        self.Q = _check_covariance("process noise covariance Q", Q, STATE_SIZE)
        self.R = _check_covariance("measurement noise covariance R", R, MEASUREMENT_SIZE)
        P0 = _check_covariance("initial covariance P0", P0, STATE_SIZE)
        x0 = np.asarray(x0, float)
        if x0.shape != (STATE_SIZE,):
            raise HexoInputError(f"ukf: x0 must have {STATE_SIZE} entries, got shape {x0.shape}")
        n = STATE_SIZE
        self._weights_mean = np.r_[0.0, np.full(2 * n, 1 / (2 * n))]  # α = 1, κ = 0: λ = 0
        self._weights_cov = np.r_[2.0, np.full(2 * n, 1 / (2 * n))]  # + 1 − α² + β, β = 2
        self._E = legs_to_chain()
        self._constants = (chain._P, chain._Q, chain._mu, np.array(chain.inertia_kg_m2, float),
                           chain.reflected_inertia_kg_m2, chain.viscous_friction_Nms_per_rad,
                           np.array([chain.link_m[0], chain.link_m[1], chain.imu_m], float))
        self._measurement = self.DeclareVectorInputPort("measurement", MEASUREMENT_SIZE)
        self._command = self.DeclareVectorInputPort("exo_command", len(JOINTS))
        self.DeclareDiscreteState(np.r_[x0, P0.ravel()])
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._update)
        self.DeclareVectorOutputPort("estimate", STATE_SIZE, self._output, prerequisites_of_calc={self.xd_ticket()})

    def step(self, mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray,
             command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One predict + update (mean, covariance) → (mean, covariance)."""
        # writable copies: one compiled signature whether the arrays come from a Context (read-only) or not
        return _ukf_step(np.array(mean, float), np.array(covariance, float), np.array(measurement, float),
                         self._E @ command, self.period_s, self.Q, self.R, self._weights_mean, self._weights_cov,
                         *self._constants)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().value()
        mean, covariance = self.step(x[:STATE_SIZE], x[STATE_SIZE:].reshape(STATE_SIZE, STATE_SIZE),
                                     self._measurement.Eval(context), self._command.Eval(context))
        discrete_state.get_mutable_vector().SetFromVector(np.concatenate((mean, covariance.ravel())))

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state_vector().value()[:STATE_SIZE])
