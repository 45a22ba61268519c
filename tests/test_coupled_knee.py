"""The forward plant of an imported spline-coupled knee (hexo_drake.models.coupled_knee): tables against the exact
coupled dynamics, accelerations against OpenSim's, and the ID → FD round trip; the knee study and ``hexo knee
simulate`` on it."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from hexo_drake.dynamics.imported_knee import ImportedKneeInverseDynamics
from hexo_drake.errors import HexoInputError
from hexo_drake.models.coupled_knee import (ORTHOSIS_BODY, CoupledKneeDynamics, CoupledKneeInverseDynamics,
                                            CoupledKneePlant, coupled_knee_dynamics, seated_knee_model)
from hexo_drake.models.seated_knee import KneeOrthosis
from hexo_drake.protocol import FlexionExtension

MODEL = "gait2392_knee_seated"
G = 9.80665


def motion(t):
    """The issue's seated motion, knee_angle_r = −60° + 45° sin πt, as flexion θ and its derivatives."""
    a, w = math.radians(45), math.pi
    return (math.radians(60) - a * np.sin(w * t), -a * w * np.cos(w * t), a * w * w * np.sin(w * t))


def test_tables_equal_the_exact_coupled_terms_between_the_grid():
    """At random angles (not the grid's midpoints, where construction measures it) the tabulated M, c, G equal
    those of the exact coupled inverse dynamics: cubic-spline error ~ h⁴ f''''/384 ≈ 1e-9 relative at 0.25°."""
    dynamics = coupled_knee_dynamics(MODEL)
    theta = np.random.default_rng(3).uniform(math.radians(-25), math.radians(160), 200)
    exact = dynamics.exact_terms(theta)
    tabulated = np.array([dynamics.terms(x) for x in theta]).T
    for name, e, t in zip("McG", exact, tabulated):
        assert np.max(np.abs(t - e)) < 1e-7 * np.max(np.abs(e)), name
    assert max(dynamics.table_error.values()) < 1e-7
    # c = ½ M' (one degree of freedom): the tables' velocity term is the derivative of their inertia
    h = 1e-5
    dM = np.array([(dynamics.terms(x + h)[0] - dynamics.terms(x - h)[0]) / (2 * h) for x in theta])
    np.testing.assert_allclose(tabulated[1], 0.5 * dM, atol=1e-6 * np.max(np.abs(exact[0])))


def test_tabulated_inverse_dynamics_is_the_exact_coupled_one():
    """The study's vectorised τ_ID (tables) against the exact coupled inverse dynamics on the issue's motion, with
    an orthosis torque and the knee stop: within 1e-7 of the torque range."""
    from hexo_drake.studies.knee import knee_stop

    strapped = coupled_knee_dynamics(MODEL)
    t = np.linspace(0.0, 4.0, 401)
    theta, thetadot, thetaddot = motion(t)
    theta = theta + math.radians(70) * (t > 3.5)  # into the stop beyond 120°
    external = 5.0 * np.sin(3 * t)
    exact = ImportedKneeInverseDynamics(strapped.inverse.model, knee_stop()).torque(theta, thetadot, thetaddot, external)
    tabulated = CoupledKneeInverseDynamics(strapped, knee_stop()).torque(theta, thetadot, thetaddot, external)
    assert np.max(np.abs(tabulated - exact)) < 1e-7 * np.ptp(exact)
    assert np.max(np.abs(knee_stop().torque(theta, thetadot))) > 10.0  # the stop was exercised


def test_orthosis_is_a_body_on_the_tibia_with_its_mass():
    """Welded to the tibia, it adds −m g dy/dθ to the gravity torque, y the height of its COM (d below the tibia
    origin, which the coupling translates): by the principle of virtual work, from the kinematics alone."""
    bare, strapped = (coupled_knee_dynamics(MODEL, KneeOrthosis(mass_kg=m)) for m in (0.0, 0.8))
    model = seated_knee_model(MODEL)
    assert ORTHOSIS_BODY in model.description.data["bodies"]

    def height(theta):  # OpenSim ground: y up; knee_angle_r = −θ
        return (model.body_poses(np.array([-theta]))[ORTHOSIS_BODY] @ np.array([0.0, -0.15, 0.0]))[1]

    for theta in np.radians([0.0, 30.0, 75.0, 110.0]):
        h = 1e-6
        expected = -0.8 * G * (height(theta + h) - height(theta - h)) / (2 * h)
        added = strapped.exact_terms(np.array([theta]))[2][0] - bare.exact_terms(np.array([theta]))[2][0]
        assert added == pytest.approx(expected, rel=1e-6, abs=1e-8)
        assert abs(added) > 0.5 * 0.8 * G * 0.15 * abs(math.cos(theta)) - 0.1  # about m g d cos θ: it is there


class _ExactTorque(LeafSystem):
    """τ_ID(t) of :func:`motion` on the exact coupled inverse dynamics, at the context's time (no table)."""

    def __init__(self, inverse: ImportedKneeInverseDynamics):
        super().__init__()
        self.inverse = inverse
        self.DeclareVectorOutputPort("torque", 2, self._calc, {self.time_ticket()})

    def _calc(self, context, output):
        theta, thetadot, thetaddot = motion(np.array([context.get_time()]))
        output.SetFromVector([self.inverse.torque(theta, thetadot, thetaddot, include_stop=False)[0], 0.0])


def _simulate(plant_dynamics: CoupledKneeDynamics, torque_dynamics: CoupledKneeDynamics, duration=2.0):
    builder = DiagramBuilder()
    plant = builder.AddSystem(CoupledKneePlant(plant_dynamics))
    source = builder.AddSystem(_ExactTorque(torque_dynamics.inverse))
    builder.Connect(source.get_output_port(), plant.get_actuation_input_port())
    log = builder.AddSystem(VectorLogSink(2, 0.01))
    builder.Connect(plant.get_state_output_port(), log.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-9, max_step_size=0.05,
                                         publish_every_time_step=False), simulator)
    theta0, thetadot0, _ = motion(np.array([0.0]))
    plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()).SetContinuousState([theta0[0], thetadot0[0]])
    simulator.AdvanceTo(duration)
    data = log.FindLog(simulator.get_context())
    return data.sample_times(), data.data()[0]


def test_forward_simulation_under_the_exact_id_torque_recovers_the_motion():
    """Round trip: the plant driven by the exact coupled τ_ID of a known motion (orthosis strapped on) retraces it
    over 2 s (a cycle). Error budget: the tables' 1e-9 relative error gives θ̈ errors ≈ 1e-8 rad/s², ≈ 2e-8 rad
    after 2 s, plus the integrator's (runge_kutta5, accuracy 1e-9): 1e-6 rad (6e-5°) is a numerics bound. The
    same torque without the orthosis' share on the plant with it (0.8 kg, 2 % of the leg's inertia) misses by
    degrees: the bound discriminates."""
    dynamics = coupled_knee_dynamics(MODEL)
    times, theta = _simulate(dynamics, dynamics)
    print(f"round trip: max |θ_FD − θ| = {np.max(np.abs(theta - motion(times)[0])):.2e} rad")
    assert np.max(np.abs(theta - motion(times)[0])) < 1e-6
    times, theta = _simulate(dynamics, coupled_knee_dynamics(MODEL, KneeOrthosis(mass_kg=0.0)))
    assert np.max(np.abs(theta - motion(times)[0])) > math.radians(1.0)


def test_acceleration_matches_opensims_forward_dynamics(shared_dir):
    """OpenSim's own forward dynamics of the seated gait2392 knee (muscles removed, the knee actuator driven): θ̈
    at random states and torques equals the plant's (no orthosis) to the import's round-off and the tables'
    1e-9."""
    opensim = pytest.importorskip("opensim")
    model = opensim.Model(str(shared_dir / "models/opensim/gait2392_knee_seated_5musc.osim"))
    forces = model.updForceSet()
    for i in reversed(range(forces.getSize())):
        if opensim.Muscle.safeDownCast(forces.get(i)) is not None:
            forces.remove(i)
    state = model.initSystem()
    knee = model.getCoordinateSet().get("knee_angle_r")
    actuator = opensim.CoordinateActuator.safeDownCast(model.getForceSet().get("knee_orthosis_r"))
    assert actuator.getOptimalForce() == 1.0
    dynamics = coupled_knee_dynamics(MODEL, KneeOrthosis(mass_kg=0.0))
    rng = np.random.default_rng(5)
    for theta, thetadot, tau in zip(rng.uniform(-0.1, 2.0, 10), rng.normal(0, 3, 10), rng.normal(0, 20, 10)):
        knee.setValue(state, -theta)
        knee.setSpeedValue(state, -thetadot)
        controls = opensim.Vector(1, -tau)  # OpenSim's knee moment is extension positive
        model.realizeVelocity(state)
        model.setControls(state, controls)
        model.realizeAcceleration(state)
        theirs = -knee.getAccelerationValue(state)
        assert dynamics.acceleration(theta, thetadot, tau) == pytest.approx(theirs, rel=1e-7, abs=1e-7)


def test_a_model_that_is_not_a_seated_knee_is_one_error():
    with pytest.raises(HexoInputError, match=r"a seated knee needs exactly one coordinate, knee_angle_r or "
                                             r"knee_angle_l; it has \['pelvis_tilt'"):
        coupled_knee_dynamics("subject01")


def test_knee_study_on_the_coupled_knee():
    """The study's virtual experiment and its replay both run on the coupled knee; noise-free, the ID of the
    performed angle matches the true torque and the replay retraces the angle, as on the fixed axis
    (tests/test_knee_study.py); and the coupled knee's ID differs from the pin's (3 % of range, the translation)."""
    from hexo_drake.models.subject import load_subject
    from hexo_drake.studies.knee import KneeScenario, Measurement, build_knee_diagram, run_phase, table_human

    quiet = Measurement(angle_noise_deg=0.0, torque_noise_Nm=0.0)
    short = FlexionExtension(period_s=4.0, cycles=1)
    scenario = KneeScenario(subject="gait2392", model=MODEL, protocol=short, measurement=quiet)
    frame, metrics = run_phase(scenario, "I")
    interior = frame.iloc[100:-100]
    torque_rmse = np.sqrt(np.mean((interior.tau_id_Nm - interior.tau_human_true_Nm) ** 2))
    assert torque_rmse < 0.01 * interior.tau_human_true_Nm.abs().max()
    assert metrics["fd_vs_performed_deg"]["rmse"] < math.degrees(3 * torque_rmse / 20.0)
    knee = build_knee_diagram(load_subject("gait2392"), scenario, "I", table_human(np.array([0.0, 1.0]), np.zeros(2)))
    assert isinstance(knee.plant, CoupledKneePlant)
    pin, _ = run_phase(KneeScenario(subject="gait2392", protocol=short, measurement=quiet), "I")
    assert np.sqrt(np.mean((pin.tau_id_Nm - frame.tau_id_Nm) ** 2)) > 0.005 * np.ptp(frame.tau_id_Nm)


def test_cli_knee_simulate_with_model(tmp_path):
    import json

    from hexo_drake.cli import main

    scenario = tmp_path / "short.yaml"
    scenario.write_text("subject: gait2392\nphases: [II]\nprotocol: {period_s: 4.0, cycles: 1}\n")
    assert main(["knee", "simulate", "--scenario", str(scenario), "--model", MODEL, "--out", str(tmp_path / "out")]) == 0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["phase_II"]["fd_vs_performed_deg"]["rmse"] < 1.0
    assert "model: gait2392_knee_seated" in (tmp_path / "out" / "scenario.yaml").read_text()
    assert main(["knee", "simulate", "--scenario", str(scenario), "--model", "subject01",
                 "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


def test_cli_knee_urdf_with_model_is_the_imported_tree_with_the_orthosis(tmp_path):
    from pydrake.multibody.plant import MultibodyPlant

    from hexo_drake.cli import main
    from hexo_drake.models.seated_knee import make_parser

    assert main(["knee", "urdf", "--model", MODEL, "--out", str(tmp_path / "knee.urdf")]) == 0
    plant = MultibodyPlant(0.0)
    make_parser(plant).AddModels(str(tmp_path / "knee.urdf"))
    plant.Finalize()
    assert plant.HasBodyNamed(ORTHOSIS_BODY) and plant.HasBodyNamed("tibia_r")
    assert plant.GetBodyByName(ORTHOSIS_BODY).default_mass() == KneeOrthosis().mass_kg
    assert main(["knee", "urdf", "--model", "subject01", "--out", str(tmp_path / "bad.urdf")]) == 2
    assert not (tmp_path / "bad.urdf").exists()
