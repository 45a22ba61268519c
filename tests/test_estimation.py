"""The reduced chain (hexo_drake.models.reduced) against the whole-body plant, and the UKF
(hexo_drake.control.estimation): covariance checks, and convergence from a wrong initial state on a noisy
standing trial of the closed loop."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from hexo_drake.control import estimation
from hexo_drake.control.estimation import STATE_SIZE, UkfParameters, UnscentedKalmanFilter, noise_covariances
from hexo_drake.control.postural import chain_coordinates
from hexo_drake.errors import HexoInputError
from hexo_drake.models.reduced import sagittal_chain
from hexo_drake.models.sensors import ExoSensorParameters
from hexo_drake.models.subject import load_subject
from hexo_drake.models.whole_body import EXO_JOINTS, HUMAN_JOINTS, WholeBodyConfig, build_whole_body
from hexo_drake.studies.balance import (SAMPLE_PERIOD_S, BalanceScenario, build_balance_diagram, initial_context,
                                       simulate_trial)


@pytest.fixture(scope="module")
def wb():
    return build_whole_body(load_subject("borgonovi2021"), WholeBodyConfig(human_posture_gains=None))


def _configuration(wb, s):
    """Plant positions with human and exoskeleton on the chain posture s, the right foot where it stands."""
    plant = wb.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, wb.standing_positions())
    foot = plant.GetBodyByName("foot_r", wb.human)
    target = plant.EvalBodyPoseInWorld(context, foot).translation()
    for prefix, instance in (("", wb.human), ("exo_", wb.exo)):
        angles = {"pelvis_pitch": -s.sum()}
        for side in ("r", "l"):
            angles.update({f"ankle_{side}": s[0], f"knee_{side}": s[1], f"hip_{side}": s[2]})
        for name, value in angles.items():
            plant.GetJointByName(prefix + name, instance).set_angle(context, value)
    offset = target - plant.EvalBodyPoseInWorld(context, foot).translation()
    for prefix, instance in (("", wb.human), ("exo_", wb.exo)):
        for axis, name in ((0, "pelvis_x"), (2, "pelvis_z")):
            joint = plant.GetJointByName(prefix + name, instance)
            joint.set_translation(context, joint.get_translation(context) + offset[axis])
    return plant.GetPositions(context)


def test_chain_is_the_whole_body_with_rigid_cuffs_and_fixed_feet(wb):
    """M(s) = Jᵀ M_plant J and the gravity torques = −Jᵀ g_plant, J = ∂q/∂s of the foot-fixed configuration;
    the chain's COM is the plant's."""
    chain = sagittal_chain(wb)
    plant = wb.plant
    context = plant.CreateDefaultContext()
    s = np.array([0.15, -0.2, 0.1])
    q = _configuration(wb, s)
    J = np.column_stack([(_configuration(wb, s + e) - _configuration(wb, s - e)) / 2e-6 for e in 1e-6 * np.eye(3)])
    plant.SetPositions(context, q)
    M = plant.CalcMassMatrix(context)
    np.testing.assert_allclose(chain.mass_matrix(s), J.T @ M @ J, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(chain.gravity_torque(s), -J.T @ plant.CalcGravityGeneralizedForces(context),
                               rtol=1e-6, atol=1e-5)
    ankle = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("foot_r", wb.human)).translation()
    com = plant.CalcCenterOfMassPositionInWorld(context, [wb.human, wb.exo]) - ankle
    np.testing.assert_allclose(chain.com(s), com[[0, 2]], atol=1e-9)


def test_compiled_process_and_measurement_are_the_numpy_chain(wb):
    """The UKF's compiled models (estimation's kernels) against the reduced chain's numpy equations
    (hexo_drake.models.reduced, the reference) on random states far from upright: the process model is two
    semi-implicit Euler substeps of ``chain.acceleration``, the measurement the encoders, ``chain.imu`` and
    the gyro bias; round-off only (1e-9 relative)."""
    chain = sagittal_chain(wb)
    ukf = _ukf(chain)
    rng = np.random.default_rng(1)
    E = estimation.legs_to_chain()
    for _ in range(20):
        x = np.r_[rng.uniform(-0.6, 0.6, 3), rng.uniform(-3, 3, 3), rng.uniform(-150, 150, 3), rng.normal(0, 0.01)]
        tau_exo = E @ rng.uniform(-35, 35, 6)
        s, sdot = x[:3], x[3:6]
        for _ in range(2):
            sdot = sdot + 0.005 * chain.acceleration(s, sdot, tau_exo + x[6:9])
            s = s + 0.005 * sdot
        propagated, measured = np.empty(STATE_SIZE), np.empty(9)
        estimation._propagate(x, propagated, tau_exo, 0.01, *ukf._constants[:6])
        np.testing.assert_allclose(propagated, np.r_[s, sdot, x[6:]], rtol=1e-9, atol=1e-12)
        sddot = chain.acceleration(x[:3], x[3:6], tau_exo + x[6:9])
        rate, specific = chain.imu(x[:3], x[3:6], sddot)
        leg = x[[2, 1, 0]]
        estimation._observe(x, measured, tau_exo, *ukf._constants)
        np.testing.assert_allclose(measured, np.r_[leg, leg, rate + x[9], specific], rtol=1e-9, atol=1e-12)


def test_sigma_points_span_the_covariance_and_survive_round_off(wb):
    """The 2n + 1 sigma points reproduce mean and covariance exactly (α = 1, κ = 0 weights); a covariance made
    slightly indefinite by round-off (a falling trial) still gives finite points, their covariance the
    matrix clipped to positive semi-definite."""
    ukf = _ukf(sagittal_chain(wb))
    rng = np.random.default_rng(2)
    A = rng.normal(size=(STATE_SIZE, STATE_SIZE))
    P = A @ A.T + 0.1 * np.eye(STATE_SIZE)
    mean = rng.normal(size=STATE_SIZE)
    X = estimation._sigma_points(mean, P)
    d = X - ukf._weights_mean @ X
    np.testing.assert_allclose(ukf._weights_mean @ X, mean, atol=1e-12)
    np.testing.assert_allclose((ukf._weights_cov[:, None] * d).T @ d, P, rtol=1e-10, atol=1e-10)
    w, V = np.linalg.eigh(P)
    w[0] = -1e-9
    indefinite = (V * w) @ V.T
    X = estimation._sigma_points(mean, indefinite)
    d = X - ukf._weights_mean @ X
    assert np.all(np.isfinite(X))
    np.testing.assert_allclose((ukf._weights_cov[:, None] * d).T @ d, (V * np.maximum(w, 1e-12)) @ V.T,
                               rtol=1e-8, atol=1e-8)


def _ukf(chain, **covariances):
    Q, R, P0 = noise_covariances(UkfParameters(), ExoSensorParameters())
    matrices = {"Q": Q, "R": R, "P0": P0, **covariances}
    return UnscentedKalmanFilter(chain, 0.01, matrices["Q"], matrices["R"], matrices["P0"], np.zeros(STATE_SIZE))


def test_non_positive_definite_covariances_are_refused(wb):
    chain = sagittal_chain(wb)
    Q, R, _ = noise_covariances(UkfParameters(), ExoSensorParameters())
    bad_Q = Q.copy()
    bad_Q[0, 0] = -1e-9
    with pytest.raises(HexoInputError, match="Q must be positive definite"):
        _ukf(chain, Q=bad_Q)
    singular = R.copy()
    singular[3, 3] = 0.0
    with pytest.raises(HexoInputError, match="R must be positive definite"):
        _ukf(chain, R=singular)
    asymmetric = np.eye(STATE_SIZE)
    asymmetric[0, 1] = 0.1
    with pytest.raises(HexoInputError, match="P0 must be finite and symmetric"):
        _ukf(chain, P0=asymmetric)
    with pytest.raises(HexoInputError, match="human_torque_rate"):
        UkfParameters(human_torque_rate_Nm_per_s=0.0)


def test_ukf_converges_from_a_wrong_initial_state_on_a_noisy_standing_trial():
    """5° off on every joint, 10 rad/s of velocity error, no human torque and no gyro bias: within 0.3 s the
    estimate is at the exoskeleton's true joint angles within the encoders' noise (3.5e-4 rad) plus the model's
    error, the COM within 1 cm of the true whole-body COM (the exoskeleton's legs sit a few mm off the human's
    on their cuffs), and the 0.01 rad/s gyro bias is being found (slowly: only through the velocity)."""
    scenario = BalanceScenario(duration_s=1.5)
    trial = build_balance_diagram(scenario, 1.0, True, None)
    s_ref = chain_coordinates()["r"] @ trial.q_ref[:9]
    wrong = np.r_[s_ref + np.radians([5.0, -5.0, 5.0]), [10.0, -10.0, 10.0], np.zeros(3), 0.0]
    frame = simulate_trial(scenario, 1.0, True, None, ukf_state=wrong).frame
    first = frame.iloc[1]
    assert abs(first.s_ankle_estimate_rad - first.s_exo_ankle_rad) < np.radians(1.0)  # one update corrects it
    late = frame[frame.time_s > 0.3]
    rms = {j: float(np.sqrt(np.mean((late[f"s_{j}_estimate_rad"] - late[f"s_exo_{j}_rad"]) ** 2)))
           for j in ("ankle", "knee", "hip")}
    com_rms = float(np.sqrt(np.mean((late.com_from_ankle_estimate_m - late.com_from_ankle_m) ** 2)))
    print(f"UKF RMS error after 0.3 s: joint angles {rms} rad, COM {1e3 * com_rms:.2f} mm, "
          f"gyro bias {late.gyro_bias_estimate_rad_per_s.iloc[-1]:.4f} rad/s (true 0.01)")
    assert max(rms.values()) < 1e-3
    assert com_rms < 0.01
    bias_error = np.abs(late.gyro_bias_estimate_rad_per_s.to_numpy() - 0.01)
    assert bias_error[-1] < 0.01 and bias_error[-1] < 0.5 * bias_error[0]  # observable, slowly (through ṡ)
    assert set(f"exo_torque_{j}_Nm" for j in EXO_JOINTS) <= set(frame.columns) and len(HUMAN_JOINTS) == 6


def _wrong_initial_state(scenario):
    """The existing convergence test's wrong guess: 5° off on every joint, 10 rad/s on every rate."""
    s_ref = chain_coordinates()["r"] @ build_balance_diagram(scenario, 1.0, True, None).q_ref[:9]
    return np.r_[s_ref + np.radians([5.0, -5.0, 5.0]), [10.0, -10.0, 10.0], np.zeros(3), 0.0]


def _recorded_trial(scenario, perturbation=None, ukf_state=None):
    """The assisted closed loop of ``simulate_trial`` (same diagram, same initial context and seed), sampled at
    the study's 100 Hz, recording what the study's frame does not: the TRUE chain state as the filter defines
    it (s = the exoskeleton's (ankle, knee, hip) joint angles, ṡ their joint velocities, both read by the
    encoders the filter fuses; the mean of the two legs), the measurement the filter is fed and its estimate,
    each at the same sample instant (the estimate is what the assistance controller uses at that instant)."""
    trial = build_balance_diagram(scenario, 1.0, True, perturbation)
    context = initial_context(trial, scenario.seed, ukf_state)
    simulator = Simulator(trial.diagram, context)
    simulator.Initialize()
    wb, plant = trial.wb, trial.wb.plant
    wb_context = wb.diagram.GetMyContextFromRoot(context)
    sensors_context = trial.sensors.GetMyContextFromRoot(context)
    ukf_context = trial.ukf.GetMyContextFromRoot(context)
    nq = plant.num_positions()
    joints = [[plant.GetJointByName(f"exo_{j}_{side}", wb.exo) for j in ("ankle", "knee", "hip")] for side in "rl"]
    rows = {"t": [], "s": [], "sdot": [], "measurement": [], "estimate": []}
    for t in np.arange(0.0, scenario.duration_s + SAMPLE_PERIOD_S / 2, SAMPLE_PERIOD_S):
        simulator.AdvanceTo(t)
        x = wb.diagram.GetOutputPort("plant_state").Eval(wb_context)
        rows["t"].append(t)
        rows["s"].append(np.mean([[x[j.position_start()] for j in leg] for leg in joints], axis=0))
        rows["sdot"].append(np.mean([[x[nq + j.velocity_start()] for j in leg] for leg in joints], axis=0))
        rows["measurement"].append(trial.sensors.GetOutputPort("measurement").Eval(sensors_context).copy())
        rows["estimate"].append(trial.ukf.GetOutputPort("estimate").Eval(ukf_context).copy())
    return trial, {k: np.array(v) for k, v in rows.items()}


def _rms(error):
    return np.sqrt(np.mean(np.square(error), axis=0))


def test_ukf_rates_beat_differentiated_encoders_on_a_noisy_standing_trial():
    """The chain RATES (what the assistance's LQR feeds back, and what an encoder-echoing filter cannot give)
    against the TRUE joint velocities, on the noisy standing trial from the wrong initial state, after 0.3 s.

    Bound from the noise: one encoder (σ = 3.5e-4 rad) differentiated at the filter's h = 0.01 s reads the
    rate with σ√2/h = 0.049 rad/s of noise; the two legs' encoders read the same chain angle, so the finite
    difference of their mean has σ/h = 0.035 rad/s. The UKF has in addition the gyro (0.003 rad/s on
    φ̇_HAT = −Σṡ) and the dynamics, so it must beat the two-leg finite difference by 15 % on the RMS over the
    three rates (σ/h / 1.15 = 0.030 rad/s) and each rate the one-encoder finite difference by 20 %
    (σ√2/h / 1.2 = 0.041 rad/s). Measured (seed 0): 0.022 / 0.033 / 0.021 rad/s (ankle / knee / hip),
    0.026 overall; the encoders' actual finite difference on the same trial 0.036 overall, a filter echoing
    the encoders with zero rates 0.039 overall (the standing body drifts by ≈ 0.03 rad/s), both refused. The
    margin is thin on the knee (0.033 vs the two-leg finite difference's 0.036): part of the error is a
    ≈ 0.01 rad/s rate bias while the gyro bias is still being found (see the convergence test)."""
    scenario = BalanceScenario(duration_s=1.5)
    _, r = _recorded_trial(scenario, ukf_state=_wrong_initial_state(scenario))
    h, sigma = scenario.ukf.period_s, scenario.sensors.encoder_noise_rad
    late = r["t"] > 0.3
    truth = r["sdot"][late]
    rate_rms = _rms(r["estimate"][late, 3:6] - truth)
    overall = float(np.sqrt(np.mean(rate_rms**2)))
    encoders = (r["measurement"][:, [2, 1, 0]] + r["measurement"][:, [5, 4, 3]]) / 2  # (ankle, knee, hip)
    differenced = np.diff(encoders, axis=0)[late[1:]] / h
    echo = {"finite difference": float(np.sqrt(np.mean(_rms(differenced - truth) ** 2))),
            "zero rates": float(np.sqrt(np.mean(_rms(truth) ** 2)))}
    message = (f"standing rate RMS error (ankle, knee, hip) {np.round(rate_rms, 4)} rad/s, overall {overall:.4f}; "
               f"bounds overall {sigma / h / 1.15:.4f}, each {sigma * np.sqrt(2) / h / 1.2:.4f}; "
               f"encoder echo {echo}")
    print(message)
    assert overall < sigma / h / 1.15, message
    assert rate_rms.max() < sigma * np.sqrt(2) / h / 1.2, message
    assert min(echo.values()) > sigma / h / 1.15, message  # the bound does refuse an echo of the encoders


def test_ukf_error_during_a_platform_translation_is_its_latency():
    """The study's default backward translation (12 cm, 0.35 m/s, 3 m/s², onset 0.5 s) at full strength,
    assisted: the estimate against the truth (``_recorded_trial``) from the onset to 1 s after it (the
    translation lasts 0.46 s; the body's largest motion follows it).

    Timing: within each period the device samples, then filters, then controls — the sensors sample
    λ = ``sample_lead_s`` (2 ms) before the control tick, the filter fuses that sample λ/2 before it, so the
    estimate the controller reads at a tick is of the state λ earlier. (It used to be 1.5-2 samples: sensors
    and filter updated at the same instants, so the filter fused the sample of the previous tick as current,
    and its result was read one tick later: angle errors 0.0035 / 0.0051 / 0.0104 rad, rates 0.078 / 0.082 /
    0.111 rad/s RMS, ≈ 1.5 h |ṡ| and 1.5 h |s̈|.)

    Measured (seed 0): angles 0.0004 / 0.0003 / 0.0003 rad (against the truth one sample earlier 0.0022 /
    0.0035 / 0.0066, ≈ h·RMS(ṡ): what a one-sample latency would score), rates 0.034 / 0.039 / 0.027 rad/s RMS
    (ankle / knee / hip), against true motions of 0.22 / 0.34 / 0.66 rad/s RMS and 2.8 / 4.8 / 6.6 rad/s² RMS
    (seeds 1-3: angles ≤ 0.0004 rad, rates ≤ 0.035 / 0.045 / 0.030 rad/s). The accelerometer's model error
    (reading − bias − the chain's specific force at the true state) is far beyond the filter's 0.3 m/s²
    allowance (1.9 / 0.55 m/s² RMS in x / z over the window, peak 5.9 m/s²: the chain's feet are fixed, so
    the platform's 3 m/s² is unmodelled, and the rigid-cuff chain has none of the cuffs' transients), but it is not what sets the error: the encoders pin the angles to
    σ = 3.5e-4 rad every sample, and so the rates to ≈ σ/h. Bounds, per joint: angle RMS < λ·RMS(ṡ) + σ (the
    sample's age plus the encoders' noise), rate RMS < λ·RMS(s̈) + σ√2/h / 1.2 (the sample's age plus the
    standing test's per-rate bound), the estimate of the current state rather than the previous sample's
    (angle error < half that against the truth one sample earlier), and the rates tracking the motion: rate
    error < 0.25 RMS(ṡ) (an encoder echo with zero rates has 1)."""
    scenario = BalanceScenario(duration_s=1.5)
    perturbation = scenario.perturbation("translation_backward", abs(scenario.translation.displacement_m))
    assert perturbation == scenario.translation  # the default profile, backward
    trial, r = _recorded_trial(scenario, perturbation)
    h, sigma = scenario.ukf.period_s, scenario.sensors.encoder_noise_rad
    lead = scenario.sensors.sample_lead_s
    t = r["t"]
    window = (t >= perturbation.onset_s) & (t <= perturbation.onset_s + 1.0)
    s, sdot = r["s"][window], r["sdot"][window]
    sddot = np.gradient(r["sdot"], h, axis=0)[window]
    angle_rms = _rms(r["estimate"][window, :3] - s)
    rate_rms = _rms(r["estimate"][window, 3:6] - sdot)
    index = np.flatnonzero(window)
    earlier = _rms(r["estimate"][index, :3] - r["s"][index - 1])
    # the accelerometer's model error: the reading held at tick k (taken λ before it, from the mean acceleration
    # over the period before) minus the chain's specific force at the true state then, bias removed
    accel = np.diff(r["sdot"], axis=0) / h
    _, model = trial.chain.imu(r["s"][index], r["sdot"][index], accel[index - 1])
    accel_error = r["measurement"][index, 7:9] - np.asarray(scenario.sensors.accelerometer_bias_m_per_s2) - model
    peak_accel_error = float(np.abs(accel_error).max())
    message = (f"translation RMS error (ankle, knee, hip): angles {np.round(angle_rms, 4)} rad "
               f"(vs the truth one sample earlier {np.round(earlier, 4)}), rates {np.round(rate_rms, 4)} rad/s; "
               f"true motion RMS {np.round(_rms(sdot), 3)} rad/s, {np.round(_rms(sddot), 2)} rad/s²; "
               f"accelerometer model error RMS {np.round(_rms(accel_error), 3)}, peak {peak_accel_error:.2f} m/s²")
    print(message)
    assert peak_accel_error > 5 * scenario.ukf.accelerometer_model_error_m_per_s2, message  # the unmodelled platform
    assert np.all(angle_rms < lead * _rms(sdot) + sigma), message
    assert np.all(angle_rms < 0.5 * earlier), message  # no sample of latency
    assert np.all(rate_rms < lead * _rms(sddot) + sigma * np.sqrt(2) / h / 1.2), message
    assert np.all(rate_rms < 0.25 * _rms(sdot)), message
