"""The seated knee + orthosis study (seed Borgonovi et al., Fig. 2 workflow).

For each phase (I assistive, II resistive): a virtual experiment produces the measurements the
seed's authors had (θ from the orthosis encoder, τ_R from the actuator), inverse dynamics recovers the
human torque from them (Eq. 2), and a forward simulation driven by that torque with the orthosis
controller in the loop (Eq. 8) is compared with the performed motion.

With ``model`` (an imported OpenSim seated knee, :mod:`hexo_drake.models.coupled_knee`) the inverse dynamics
and every plant are its spline-coupled knee instead of the subject's fixed axis.

Every simulation of a knee Diagram checks, after each integrator step, that the knee stays within
what a knee can do (:func:`knee_limits`: its reachable range and speed, the muscles' and the
actuator's torque capacity); leaving it ends the run as diverged, with the time and the reason.
"""

import dataclasses
import math

import numpy as np
import pandas as pd
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Multiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from pydrake.multibody.plant import MultibodyPlant

from hexo_drake.control.impedance import ImpedanceController, ImpedanceGains
from hexo_drake.control.sea import SeaParameters, SeriesElasticActuator
from hexo_drake.control.voluntary import VoluntaryGains, VoluntaryKneeTorque
from hexo_drake.dynamics.differentiation import Differentiation, differentiate
from hexo_drake.dynamics.inverse import KneeInverseDynamics
from hexo_drake.errors import HexoInputError
from hexo_drake.metrics import tracking_metrics
from hexo_drake.models.coupled_knee import CoupledKneeInverseDynamics, CoupledKneePlant, coupled_knee_dynamics
from hexo_drake.models.joint_limits import JointStop, joint_stop_system
from hexo_drake.models.seated_knee import (KNEE_MAX_SPEED_RAD_PER_S, KNEE_RANGE_DEG, KNEE_REACHABLE_DEG,
                                           STANDARD_GRAVITY, KneeOrthosis, add_seated_knee, seated_knee_plant)
from hexo_drake.models.subject import DEFAULT_SUBJECT, Subject, load_subject
from hexo_drake.protocol import PHASE_SHIFT_RAD, PHASES, FlexionExtension, ReferenceSource
from hexo_drake.simulation import (IntegratorConfig, Limit, make_simulator, register_limits, sample_outputs,
                                   simulate_dense)

MAX_SAMPLES_PER_TRIAL = 300_000
"""Samples (protocol duration × measurement.sample_rate_hz) a trial may record, checked before anything
runs: 300 s at 1 kHz (:data:`hexo_drake.protocol.MAX_TRIAL_DURATION_S`), ≈ 1 GB while the trial runs."""

KNEE_EXTENSION_C1 = 0.163
"""Peak isometric knee extension torque / (body mass × height × g) of 18-25 year old men, the largest of
the knee rows of Anderson, Madigan & Nussbaum 2007 (J Biomech 40:3105, Table 3; ``data/anderson2007_mtg.json``):
≈ 240 N·m for the default subject."""


@dataclasses.dataclass(frozen=True)
class Measurement:
    """The virtual experiment's sensors. Defaults ASSUMED: 1 kHz (the ExoTAO control loop rate), an
    encoder of 0.05° RMS noise and a spring-deflection torque of 0.1 N·m RMS noise, Gaussian, seeded."""

    sample_rate_hz: float = 1000.0
    angle_noise_deg: float = 0.05
    torque_noise_Nm: float = 0.1
    seed: int = 0

    def __post_init__(self):
        if self.sample_rate_hz <= 0 or self.angle_noise_deg < 0 or self.torque_noise_Nm < 0:
            raise HexoInputError("measurement: sample_rate_hz must be > 0 and noise levels >= 0")


@dataclasses.dataclass(frozen=True)
class KneeScenario:
    """Everything one run of the knee study depends on (``experiments/knee_*.yaml``)."""

    subject: str = DEFAULT_SUBJECT
    anthropometry: str = "gait2392"
    model: str | None = None
    """An imported OpenSim seated knee (``gait2392_knee_seated``, an imported ``.json`` or an ``.osim``, imported
    once with the opensim extra) instead of the subject's fixed-axis knee: its spline-coupled knee in the inverse
    dynamics and in every simulation (:mod:`hexo_drake.models.coupled_knee`); ``subject`` still sets the torque
    limits, ``anthropometry`` is not used. Default: none."""
    orthosis: KneeOrthosis = KneeOrthosis()
    impedance: ImpedanceGains = ImpedanceGains()
    sea: SeaParameters | None = None
    protocol: FlexionExtension = FlexionExtension()
    phases: list[str] = dataclasses.field(default_factory=lambda: list(PHASES))
    voluntary: VoluntaryGains = VoluntaryGains()
    measurement: Measurement = Measurement()
    anticipation: bool = True
    """The subject's feedforward includes the orthosis torque expected along its reference, as after
    practice with a predictable device (humans learn such force fields: Shadmehr & Mussa-Ivaldi 1994,
    J Neurosci 14:3208-3224); feedback corrects the rest."""
    differentiation: Differentiation = Differentiation()
    integrator: IntegratorConfig = IntegratorConfig()

    def __post_init__(self):
        if not self.phases:
            raise HexoInputError(f"phases: must list at least one of {list(PHASES)}, got []")
        for phase in self.phases:
            if phase not in PHASES:
                raise HexoInputError(f"phases: {phase!r} is not one of {list(PHASES)}")
        if len(set(self.phases)) != len(self.phases):
            raise HexoInputError(f"phases: each phase at most once, got {self.phases}")
        load_subject(self.subject)
        if self.model is not None:
            coupled_knee_dynamics(self.model, self.orthosis)
        rate, duration = self.measurement.sample_rate_hz, self.protocol.duration_s
        samples = math.floor(duration * rate) + 1
        if samples > MAX_SAMPLES_PER_TRIAL:
            raise HexoInputError(f"measurement.sample_rate_hz: {rate:g} Hz over the {duration:g} s protocol is "
                                 f"{samples:.4g} samples per trial, more than the {MAX_SAMPLES_PER_TRIAL} a trial may "
                                 "hold (≈ 3 kB each while it runs)")
        d = self.differentiation
        if d.method == "savgol":
            window = int(round(d.window_s * rate)) | 1
            if not d.order < window <= samples:
                raise HexoInputError(f"differentiation.window_s: {d.window_s:g} s at measurement.sample_rate_hz "
                                     f"{rate:g} is {window} samples; need more than differentiation.order "
                                     f"({d.order}) and at most the trial's {samples} samples")
        elif samples < d.order + 2:
            raise HexoInputError(f"measurement.sample_rate_hz: {rate:g} Hz gives {samples} samples per trial; "
                                 f"differentiation needs at least {d.order + 2}")


def knee_stop() -> JointStop:
    return JointStop(*(math.radians(v) for v in KNEE_RANGE_DEG))


def knee_inverse_dynamics(subject: Subject, scenario: KneeScenario):
    """Eq. 2 on the scenario's knee + orthosis: the subject's fixed-axis knee, or the ``model``'s coupled knee
    (:class:`~hexo_drake.models.coupled_knee.CoupledKneeInverseDynamics`); both with the knee stops."""
    if scenario.model is not None:
        return CoupledKneeInverseDynamics(coupled_knee_dynamics(scenario.model, scenario.orthosis), knee_stop())
    return KneeInverseDynamics(seated_knee_plant(subject, scenario.orthosis, scenario.anthropometry), knee_stop())


def knee_limits(subject: Subject, scenario: KneeScenario) -> list[Limit]:
    """What a knee Diagram's outputs cannot physically do (a simulation that does it has diverged):

    - θ outside :data:`~hexo_drake.models.seated_knee.KNEE_REACHABLE_DEG`, |θ̇| above
      :data:`~hexo_drake.models.seated_knee.KNEE_MAX_SPEED_RAD_PER_S`;
    - |τ_H| above twice the subject's peak isometric knee extension torque (:data:`KNEE_EXTENSION_C1`
      × m h g): lengthening muscle reaches at most ≈ 1.5-1.8 times its isometric force (Hill-type
      force-velocity curves; gait2392's Thelen 2003 muscles: 1.8);
    - |τ_R| above twice the actuator's peak: ``impedance.torque_limit_Nm`` (the ideal actuator, which
      saturates there) or the SEA motor's ``motor_torque_limit_Nm`` (the spring can pass the motor's
      torque only while the rotor decelerates)."""
    lo, hi = (math.radians(v) for v in KNEE_REACHABLE_DEG)
    human = 2 * KNEE_EXTENSION_C1 * subject.mass_kg * subject.height_m * STANDARD_GRAVITY
    actuator = scenario.sea.motor_torque_limit_Nm if scenario.sea is not None else scenario.impedance.torque_limit_Nm
    degrees = {"unit": "°", "scale": 180 / math.pi}
    return [
        Limit("knee_state", 0, lo, hi, "knee angle θ", "the range no knee leaves (KNEE_REACHABLE_DEG)", **degrees),
        Limit("knee_state", 1, -KNEE_MAX_SPEED_RAD_PER_S, KNEE_MAX_SPEED_RAD_PER_S, "knee velocity θ̇",
              "faster than any knee moves (KNEE_MAX_SPEED_RAD_PER_S)", unit=" rad/s"),
        Limit("human_torque", 0, -human, human, "human knee torque τ_H",
              f"beyond the muscles' capacity (2 × peak isometric extension torque of subject '{subject.name}')",
              unit=" N·m"),
        Limit("orthosis_torque", 0, -2 * actuator, 2 * actuator, "orthosis torque τ_R",
              "beyond the actuator's capacity (2 × its peak torque)", unit=" N·m"),
    ]


@dataclasses.dataclass
class KneeDiagram:
    """An assembled seated-knee Diagram, the ports worth sampling, and how to set its initial state."""

    diagram: object
    plant: MultibodyPlant | CoupledKneePlant
    ports: dict
    initializers: list = dataclasses.field(default_factory=list)

    def initial_context(self, theta0: float, thetadot0: float = 0.0):
        """The knee at rest-consistent (θ0, θ̇0); every initializer then sets its own system's state."""
        context = self.diagram.CreateDefaultContext()
        self.plant.GetMyMutableContextFromRoot(context).SetContinuousState([theta0, thetadot0])  # [q, v] of either
        for initialize in self.initializers:
            initialize(context, theta0, thetadot0)
        return context


@dataclasses.dataclass
class HumanTorque:
    """What a human model adds to a knee Diagram: its torque port, ports to record, initializers."""

    torque: object
    recorded: dict = dataclasses.field(default_factory=dict)
    initializers: list = dataclasses.field(default_factory=list)


def table_human(times: np.ndarray, torques: np.ndarray, name: str = "human_torque_table"):
    """τ_H(t) played back from a table (e.g. τ_ID), first-order hold between samples."""

    def add(builder, knee_state, reference, scenario):
        table = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, torques.reshape(1, -1))))
        table.set_name(name)
        return HumanTorque(table.get_output_port())

    return add


def voluntary_human(times: np.ndarray, feedforward: np.ndarray):
    """The torque-driven virtual subject (:mod:`hexo_drake.control.voluntary`)."""

    def add(builder, knee_state, reference, scenario):
        person = builder.AddSystem(VoluntaryKneeTorque(scenario.voluntary))
        table = table_human(times, feedforward, "feedforward_table")(builder, knee_state, reference, scenario)
        builder.Connect(table.torque, person.GetInputPort("feedforward"))
        builder.Connect(reference.GetOutputPort("state"), person.GetInputPort("reference"))
        builder.Connect(knee_state, person.GetInputPort("knee_state"))
        return HumanTorque(person.GetOutputPort("torque"))

    return add


def build_knee_diagram(subject: Subject, scenario: KneeScenario, phase: str, add_human) -> KneeDiagram:
    """The seated knee, the orthosis (impedance control, ideal actuator or SEA) and a human model.

    ``add_human(builder, knee_state_port, subject_reference, scenario) -> HumanTorque`` adds the
    person (:func:`table_human`, :func:`voluntary_human`, or a neuromuscular model)."""
    builder = DiagramBuilder()
    if scenario.model is not None:
        plant = builder.AddSystem(CoupledKneePlant(coupled_knee_dynamics(scenario.model, scenario.orthosis)))
    else:
        plant = builder.AddSystem(MultibodyPlant(0.0))
        plant.set_name("plant")
        add_seated_knee(plant, subject, scenario.orthosis, scenario.anthropometry)
        plant.Finalize()
    state = plant.get_state_output_port()

    subject_reference = builder.AddSystem(ReferenceSource(scenario.protocol))
    orthosis_reference = builder.AddSystem(ReferenceSource(scenario.protocol, PHASE_SHIFT_RAD[phase]))
    orthosis_reference.set_name("orthosis_reference")
    impedance = builder.AddSystem(ImpedanceController(scenario.impedance))
    builder.Connect(orthosis_reference.GetOutputPort("state"), impedance.GetInputPort("reference"))
    builder.Connect(state, impedance.GetInputPort("knee_state"))
    orthosis_torque = impedance.GetOutputPort("torque")
    initializers = []
    if scenario.sea is not None:
        sea = builder.AddSystem(SeriesElasticActuator(scenario.sea))
        builder.Connect(orthosis_torque, sea.GetInputPort("torque_command"))
        builder.Connect(state, sea.GetInputPort("knee_state"))
        orthosis_torque = sea.GetOutputPort("torque")

        def relax_spring(context, theta0, thetadot0):  # the spring starts relaxed, the motor with the knee
            sea.GetMyMutableContextFromRoot(context).SetContinuousState([theta0, thetadot0])

        initializers.append(relax_spring)

    human = add_human(builder, state, subject_reference, scenario)
    stops = builder.AddSystem(joint_stop_system([knee_stop()]))
    builder.Connect(state, stops.get_input_port())
    knee_passive_and_human = builder.AddSystem(Adder(2, 1))
    builder.Connect(human.torque, knee_passive_and_human.get_input_port(0))
    builder.Connect(stops.get_output_port(), knee_passive_and_human.get_input_port(1))
    actuation = builder.AddSystem(Multiplexer([1, 1]))  # actuator order: human_knee, orthosis_knee
    builder.Connect(knee_passive_and_human.get_output_port(), actuation.get_input_port(0))
    builder.Connect(orthosis_torque, actuation.get_input_port(1))
    builder.Connect(actuation.get_output_port(), plant.get_actuation_input_port())
    recorded = {"knee_state": state, "human_torque": human.torque, "orthosis_torque": orthosis_torque,
                "reference": subject_reference.GetOutputPort("state"),
                "orthosis_reference": orthosis_reference.GetOutputPort("state"), **human.recorded}
    for name, port in recorded.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name(f"seated_knee_phase_{phase}")
    register_limits(diagram, knee_limits(subject, scenario))
    return KneeDiagram(diagram, plant, {name: diagram.GetOutputPort(name) for name in recorded},
                       initializers + human.initializers)


def run_forward(knee: KneeDiagram, times: np.ndarray, theta0: float, thetadot0: float,
                integrator: IntegratorConfig) -> dict[str, np.ndarray]:
    """Simulate over ``times`` (seed Eq. 8) and sample every port at them."""
    context = knee.initial_context(theta0, thetadot0)
    simulator = make_simulator(knee.diagram, integrator)
    simulator.reset_context(context)
    trajectory = simulate_dense(simulator, float(times[-1]))
    return sample_outputs(knee.diagram, knee.diagram.CreateDefaultContext(), trajectory, times, knee.ports)


def subject_feedforward(scenario: KneeScenario, inverse: KneeInverseDynamics | CoupledKneeInverseDynamics, phase: str,
                        times: np.ndarray) -> np.ndarray:
    """τ_ff(t): the subject's internal-model torque along its reference (inverse dynamics of θ_d on
    its own leg + orthosis), less the orthosis torque it expects there if ``scenario.anticipation``; ``inverse``
    is the scenario's own knee (:func:`knee_inverse_dynamics`)."""
    reference, velocity, acceleration = scenario.protocol.reference(times)
    feedforward = inverse.torque(reference, velocity, acceleration, include_stop=False)
    if scenario.anticipation:
        orthosis_reference, _, _ = scenario.protocol.reference(times, PHASE_SHIFT_RAD[phase])
        feedforward = feedforward - scenario.impedance.torque(orthosis_reference, reference, velocity)
    return feedforward


def run_phase(scenario: KneeScenario, phase: str) -> tuple[pd.DataFrame, dict]:
    """One phase of the study: experiment → measurements → τ_ID → forward simulation → metrics."""
    subject = load_subject(scenario.subject)
    protocol, m = scenario.protocol, scenario.measurement
    times = np.arange(0.0, protocol.duration_s + 0.5 / m.sample_rate_hz, 1.0 / m.sample_rate_hz)
    inverse = knee_inverse_dynamics(subject, scenario)
    ref, ref_dot, _ = protocol.reference(times)
    feedforward = subject_feedforward(scenario, inverse, phase, times)

    experiment = build_knee_diagram(subject, scenario, phase, voluntary_human(times, feedforward))
    truth = run_forward(experiment, times, ref[0], ref_dot[0], scenario.integrator)
    rng = np.random.default_rng([m.seed, PHASES.index(phase)])
    theta_true = truth["knee_state"][:, 0]
    theta_measured = theta_true + rng.normal(0.0, math.radians(m.angle_noise_deg), len(times))
    tau_r_measured = truth["orthosis_torque"][:, 0] + rng.normal(0.0, m.torque_noise_Nm, len(times))

    theta_s, thetadot_s, thetaddot_s = differentiate(times, theta_measured, scenario.differentiation)
    tau_id = inverse.torque(theta_s, thetadot_s, thetaddot_s, tau_r_measured)

    replay = build_knee_diagram(subject, scenario, phase, table_human(times, tau_id))
    forward = run_forward(replay, times, theta_s[0], thetadot_s[0], scenario.integrator)
    theta_fd = forward["knee_state"][:, 0]

    frame = pd.DataFrame({
        "time_s": times, "phase": phase,
        "theta_ref_deg": np.degrees(ref),
        "theta_orthosis_ref_deg": np.degrees(truth["orthosis_reference"][:, 0]),
        "theta_true_deg": np.degrees(theta_true),
        "theta_measured_deg": np.degrees(theta_measured),
        "tau_orthosis_true_Nm": truth["orthosis_torque"][:, 0],
        "tau_orthosis_measured_Nm": tau_r_measured,
        "tau_human_true_Nm": truth["human_torque"][:, 0],
        "tau_id_Nm": tau_id,
        "theta_fd_deg": np.degrees(theta_fd),
        "tau_orthosis_fd_Nm": forward["orthosis_torque"][:, 0],
    })
    metrics = {
        "fd_vs_performed_deg": tracking_metrics(np.degrees(theta_fd), np.degrees(theta_measured)),
        "fd_vs_reference_deg": tracking_metrics(np.degrees(theta_fd), np.degrees(ref)),
        "performed_vs_reference_deg": tracking_metrics(np.degrees(theta_measured), np.degrees(ref)),
        "tau_id_vs_true_Nm": tracking_metrics(tau_id, truth["human_torque"][:, 0]),
        "peak_abs_Nm": {"tau_orthosis": float(np.abs(tau_r_measured).max()),
                        "tau_id": float(np.abs(tau_id).max()),
                        "tau_human_true": float(np.abs(truth["human_torque"][:, 0]).max())},
    }
    return frame, metrics


def run_knee_study(scenario: KneeScenario, progress=print) -> tuple[pd.DataFrame, dict]:
    """All phases of ``scenario``: one tidy table (a row per sample and phase) and the metrics."""
    frames, metrics = [], {}
    for phase in scenario.phases:
        progress(f"knee phase {phase}: experiment, inverse dynamics, forward simulation")
        frame, metrics[f"phase_{phase}"] = run_phase(scenario, phase)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True), metrics
