"""The EMG-driven knee study (seed Borgonovi et al., Fig. 2 workflow, Figs. 3–6), end to end.

1. Virtual experiment: the neuromusculoskeletal virtual subject (:mod:`hexo_drake.models.virtual_subject`)
   wears the orthosis under impedance control (SEA by default) in Phase I and Phase II; the
   "measurements" are θ from the SEA encoder, τ_R from the SEA spring, and 2 kHz surface EMG of the five
   measured muscles (plus an MVC trial).
2. The pipeline sees only those and the nominal model: τ_ID by inverse dynamics (Eq. 2), τ_EMG by the
   EMG chain (Eqs. 3–7), both driving forward simulations (Eq. 8) with the orthosis in the loop.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
from pydrake.systems.primitives import LogVectorOutput

from hexo_drake.activation import ActivationDynamics, ActivationParameters
from hexo_drake.calibration import CalibrationResult, CalibrationSpec, EmgModelParameters, calibrate, segment_from_chain
from hexo_drake.control.neural import NeuralControl, NeuralKneeController, inverse_activation
from hexo_drake.control.sea import SeaParameters
from hexo_drake.dynamics.differentiation import differentiate
from hexo_drake.emg import EmgProcessing, design_filters, process_emg
from hexo_drake.emg_assisted import EmgAssistedResult, EmgAssistedWeights, emg_assisted
from hexo_drake.emg_torque import emg_to_knee_torque
from hexo_drake.errors import HexoInputError, require_positive
from hexo_drake.timing import StageTimer
from hexo_drake.metrics import tracking_metrics
from hexo_drake.models.subject import Subject, load_subject
from hexo_drake.models.virtual_subject import (EMG_CHANNELS, VirtualSubjectConfig, mvc_trial, synthesize_emg,
                                               true_muscles)
from hexo_drake.muscles.geometry import OTHER_KNEE_MUSCLES, MuscleSet, knee_muscles
from hexo_drake.muscles.hill import HillMuscles
from hexo_drake.protocol import PHASES, FlexionExtension
from hexo_drake.simulation import make_simulator, sample_outputs, simulate_dense
from hexo_drake.studies.knee import (HumanTorque, KneeScenario, build_knee_diagram, knee_inverse_dynamics, run_forward,
                                     subject_feedforward, table_human)


def neuromuscular_human(muscles: MuscleSet, shape_factor: float, control: NeuralControl,
                        times: np.ndarray, feedforward: np.ndarray, tendon: str = "rigid",
                        log_excitation: bool = True):
    """The virtual subject's neuromusculoskeletal knee: neural controller → activation dynamics (its own
    Eq. 3) → Hill muscles (Eqs. 4–7). Records ``activation`` and ``muscle_force``; the held
    excitations are logged at the controller's rate (they are discrete state, not in the dense
    trajectory)."""

    def add(builder, knee_state, reference, scenario):
        n = len(muscles.names)
        brain = builder.AddSystem(NeuralKneeController(muscles, shape_factor, control, tendon))
        brain.set_name("neural_controller")
        feed = table_human(times, feedforward, "feedforward_table")(builder, knee_state, reference, scenario)
        builder.Connect(feed.torque, brain.GetInputPort("feedforward"))
        builder.Connect(reference.GetOutputPort("state"), brain.GetInputPort("reference"))
        builder.Connect(knee_state, brain.GetInputPort("knee_state"))
        activation = builder.AddSystem(ActivationDynamics(n, ActivationParameters(shape_factor=shape_factor)))
        activation.set_name("activation_dynamics")
        builder.Connect(brain.GetOutputPort("excitation"), activation.GetInputPort("excitation"))
        hill = builder.AddSystem(HillMuscles(muscles, tendon))
        hill.set_name("true_muscles")
        builder.Connect(activation.GetOutputPort("activation"), hill.GetInputPort("activation"))
        builder.Connect(knee_state, hill.GetInputPort("knee_state"))
        if log_excitation:
            logger = LogVectorOutput(brain.GetOutputPort("excitation"), builder, control.update_period_s)
            logger.set_name("excitation_log")
        floor = inverse_activation(np.array(control.cocontraction), shape_factor)

        def at_rest(context, theta0, thetadot0):
            brain.prime_delay_line(brain.GetMyMutableContextFromRoot(context), theta0, thetadot0)
            activation.GetMyMutableContextFromRoot(context).SetContinuousState(np.full(n, floor))

        return HumanTorque(hill.GetOutputPort("knee_torque"),
                           {"activation": activation.GetOutputPort("activation"),
                            "muscle_force": hill.GetOutputPort("muscle_force")}, [at_rest])

    return add


def _default_knee() -> KneeScenario:
    return KneeScenario(sea=SeaParameters())


@dataclasses.dataclass(frozen=True)
class CalibrationTrial:
    """The trial the EMG model is calibrated on, separate from the Phase I/II trials it is tested on:
    Phase I at a different pace (ASSUMED: 5 s cycles, 2 cycles)."""

    phase: str = "I"
    period_s: float = 5.0
    cycles: int = 2

    def __post_init__(self):
        require_positive(self, "calibration", ("period_s", "cycles"))


@dataclasses.dataclass(frozen=True)
class EmgKneeScenario:
    """The EMG-driven knee study (``experiments/reproduce_knee.yaml``). The orthosis defaults to the
    SEA model, since the seed's τ_R is read from the SEA spring (§2.1)."""

    knee: KneeScenario = dataclasses.field(default_factory=_default_knee)
    virtual_subject: VirtualSubjectConfig = VirtualSubjectConfig()
    neural: NeuralControl = NeuralControl()
    processing: EmgProcessing = EmgProcessing()
    activation: ActivationParameters = ActivationParameters()
    calibration: CalibrationTrial = CalibrationTrial()
    calibration_rate_hz: float = 100.0
    calibration_spec: CalibrationSpec = CalibrationSpec()
    emg_assisted: EmgAssistedWeights = EmgAssistedWeights()
    """Weights of the EMG-assisted mode (:mod:`hexo_drake.emg_assisted`): the five measured muscles stay
    near their calibrated EMG activations, the eight unmeasured gait2392 knee muscles are solved so the
    torque tracks τ_ID."""
    tendon: str = "elastic"
    """Tendon model of the pipeline's and of the virtual subject's Hill muscles: gait2392's Thelen
    muscles have compliant tendons, and with the hip at 90° a rigid tendon overloads the hamstrings'
    passive force near extension (~37 against ~15 N·m at 0°)."""

    def __post_init__(self):
        if self.calibration.phase not in PHASES:
            raise HexoInputError(f"calibration.phase must be one of {list(PHASES)}")
        if self.calibration_rate_hz <= 0:
            raise HexoInputError("calibration_rate_hz must be > 0")
        try:  # the virtual subject's sEMG rate is known before any work: check the band against it now
            design_filters(self.processing, self.virtual_subject.emg_rate_hz)
        except HexoInputError as error:
            raise HexoInputError(f"processing.bandpass_hz: {error}") from None


@dataclasses.dataclass
class Trial:
    """One virtual trial: what the pipeline may see (``measured``) and the truth it may not."""

    name: str
    phase: str
    scenario: KneeScenario
    times: np.ndarray
    measured: dict
    truth: dict
    truth_muscles: tuple[str, ...]
    emg: pd.DataFrame


def run_trial(scenario: EmgKneeScenario, name: str, phase: str, protocol: FlexionExtension, index: int,
              subject: Subject, muscles: MuscleSet) -> Trial:
    """The virtual experiment of one trial (module doc, step 1)."""
    knee = dataclasses.replace(scenario.knee, protocol=protocol)
    m = knee.measurement
    times = np.arange(0.0, protocol.duration_s + 0.5 / m.sample_rate_hz, 1.0 / m.sample_rate_hz)
    inverse = knee_inverse_dynamics(subject, knee)
    reference, _, _ = protocol.reference(times)
    human = neuromuscular_human(muscles, scenario.virtual_subject.true_shape_factor, scenario.neural, times,
                                subject_feedforward(knee, inverse, phase, times), scenario.tendon)
    experiment = build_knee_diagram(subject, knee, phase, human)
    context = experiment.initial_context(reference[0])
    simulator = make_simulator(experiment.diagram, knee.integrator)
    simulator.reset_context(context)
    trajectory = simulate_dense(simulator, float(times[-1]))
    truth = sample_outputs(experiment.diagram, experiment.diagram.CreateDefaultContext(), trajectory, times,
                           experiment.ports)
    log = experiment.diagram.GetSubsystemByName("excitation_log").FindLog(simulator.get_context())
    rng = np.random.default_rng([m.seed, index])
    measured = {
        "theta": truth["knee_state"][:, 0] + rng.normal(0.0, math.radians(m.angle_noise_deg), times.size),
        "tau_orthosis": truth["orthosis_torque"][:, 0] + rng.normal(0.0, m.torque_noise_Nm, times.size),
    }
    measured_muscles = [muscles.names.index(n) for n in EMG_CHANNELS]
    emg = synthesize_emg(log.sample_times(), log.data().T[:, measured_muscles], tuple(EMG_CHANNELS),
                         scenario.virtual_subject, index)
    return Trial(name, phase, knee, times, measured, truth, muscles.names, emg)


def _on_grid(table: pd.DataFrame, column: str, times: np.ndarray) -> np.ndarray:
    return np.interp(times, table.time_s.to_numpy(), table[column].to_numpy())


def human_torques(trial: Trial, subject: Subject, scenario: EmgKneeScenario, mvc_mV: dict,
                  parameters: EmgModelParameters | None) -> tuple[np.ndarray, pd.DataFrame, np.ndarray]:
    """The pipeline's τ_ID and τ_EMG (step 2) on the trial's 1 kHz grid, and the EMG-chain table."""
    knee = trial.scenario
    theta, thetadot, thetaddot = differentiate(trial.times, trial.measured["theta"], knee.differentiation)
    tau_id = knee_inverse_dynamics(subject, knee).torque(theta, thetadot, thetaddot, trial.measured["tau_orthosis"])
    nominal = knee_muscles(subject, tuple(EMG_CHANNELS))
    activation, scale, delay = scenario.activation, None, 0.0
    if parameters is not None:
        nominal = parameters.muscles(nominal)
        activation = dataclasses.replace(activation, shape_factor=parameters.shape_factor)
        scale, delay = parameters.r_scale, parameters.delay_s
    t_emg = trial.emg.time_s.to_numpy()
    chain = emg_to_knee_torque(trial.emg, np.interp(t_emg, trial.times, theta), nominal,
                               knee_velocity_rad_s=np.interp(t_emg, trial.times, thetadot),
                               processing=scenario.processing, activation=activation, mvc_mV=mvc_mV,
                               tendon=scenario.tendon, excitation_scale=scale, excitation_delay_s=delay)
    return tau_id, chain, _on_grid(chain, "tau_emg_Nm", trial.times)


def mvc_values(scenario: EmgKneeScenario) -> dict[str, float]:
    """R per channel (mV): the envelope peak of the synthetic MVC trial, as the seed's authors had."""
    trial = mvc_trial(tuple(EMG_CHANNELS), scenario.virtual_subject)
    channels = list(EMG_CHANNELS.values())
    raw = trial[[f"emg_{c}_mV" for c in channels]].to_numpy()
    processed = process_emg(raw, scenario.virtual_subject.emg_rate_hz, channels, processing=scenario.processing)
    return dict(zip(channels, processed.r_mV.tolist()))


def calibrate_on(trial: Trial, chain: pd.DataFrame, subject: Subject,
                 scenario: EmgKneeScenario) -> CalibrationResult:
    """Fit α, A, R to τ_ID on ``trial`` (hexo_drake.calibration), away from the filters' end effects."""
    theta, thetadot, thetaddot = differentiate(trial.times, trial.measured["theta"], trial.scenario.differentiation)
    segment = segment_from_chain(chain, tuple(EMG_CHANNELS), trial.times, theta, thetadot, thetaddot,
                                 trial.measured["tau_orthosis"], scenario.calibration_rate_hz,
                                 trial.times[0] + EDGE_S, trial.times[-1] - EDGE_S)
    knee = trial.scenario
    inverse = knee_inverse_dynamics(subject, knee)
    return calibrate([segment], scenario.calibration_rate_hz, knee_muscles(subject, tuple(EMG_CHANNELS)),
                     scenario.activation, inverse, scenario.calibration_spec, scenario.tendon)


def assisted_muscles(subject: Subject, parameters: EmgModelParameters) -> MuscleSet:
    """Every gait2392 knee muscle for the EMG-assisted mode: the five measured ones as calibrated (α, l_opt,
    l_ts), the eight unmeasured ones nominal."""
    nominal = knee_muscles(subject, tuple(EMG_CHANNELS) + OTHER_KNEE_MUSCLES)
    five = parameters.muscles(knee_muscles(subject, tuple(EMG_CHANNELS)))

    def merged(field):
        calibrated = dict(zip(five.names, getattr(five, field)))
        return tuple(calibrated.get(m, v) for m, v in zip(nominal.names, getattr(nominal, field)))

    return dataclasses.replace(nominal, alpha=merged("alpha"), optimal_fiber_length_m=merged("optimal_fiber_length_m"),
                               tendon_slack_length_m=merged("tendon_slack_length_m"))


def assisted_torque(trial: Trial, subject: Subject, scenario: EmgKneeScenario, chain: pd.DataFrame,
                    tau_id: np.ndarray, parameters: EmgModelParameters) -> EmgAssistedResult:
    """The EMG-assisted mode on ``trial``'s grid: the calibrated chain's activations of the five measured
    muscles, the other knee muscles solved so the torque tracks τ_ID (:func:`hexo_drake.emg_assisted.emg_assisted`)."""
    theta, thetadot, _ = differentiate(trial.times, trial.measured["theta"], trial.scenario.differentiation)
    measured = tuple(EMG_CHANNELS)
    emg = np.column_stack([_on_grid(chain, f"activation_{m}", trial.times) for m in measured])
    return emg_assisted(assisted_muscles(subject, parameters), measured, np.clip(emg, 0.0, 1.0), theta, thetadot,
                        tau_id, tendon=scenario.tendon, weights=scenario.emg_assisted)


def forward_angle(trial: Trial, subject: Subject, torque: np.ndarray) -> np.ndarray:
    """θ̂ of the forward simulation driven by ``torque`` with the orthosis in the loop (Eq. 8)."""
    knee = build_knee_diagram(subject, trial.scenario, trial.phase, table_human(trial.times, torque))
    theta, thetadot, _ = differentiate(trial.times, trial.measured["theta"], trial.scenario.differentiation)
    return run_forward(knee, trial.times, theta[0], thetadot[0], trial.scenario.integrator)["knee_state"][:, 0]


def _phase_table(trial: Trial, tau_id, chain, tau_emg, tau_emg_cal, assisted: EmgAssistedResult,
                 fd: dict) -> pd.DataFrame:
    frame = pd.DataFrame({
        "time_s": trial.times, "phase": trial.phase,
        "theta_ref_deg": np.degrees(trial.truth["reference"][:, 0]),
        "theta_measured_deg": np.degrees(trial.measured["theta"]),
        "tau_orthosis_measured_Nm": trial.measured["tau_orthosis"],
        "tau_true_Nm": trial.truth["human_torque"][:, 0],
        "tau_id_Nm": tau_id, "tau_emg_Nm": tau_emg, "tau_emg_calibrated_Nm": tau_emg_cal,
        "tau_emg_assisted_Nm": assisted.torque_Nm,
        **{f"theta_fd_{k}_deg": np.degrees(v) for k, v in fd.items()},
    })
    for m in EMG_CHANNELS:
        frame[f"activation_{m}"] = _on_grid(chain, f"activation_{m}", trial.times)
    for i, m in enumerate(assisted.muscles):
        frame[f"activation_assisted_{m}"] = assisted.activation[:, i]
    true_names = trial.truth_muscles
    for i, m in enumerate(true_names):
        frame[f"activation_true_{m}"] = trial.truth["activation"][:, i]
    return frame


EDGE_S = 0.5
"""Seconds left out at each end of a trial in the metrics: the zero-phase filters' and the
differentiator's end effects (the 6 Hz envelope settles in ~0.16 s, the 51 ms window in 0.03 s)."""


def _phase_metrics(frame: pd.DataFrame) -> dict:
    t = frame.time_s
    interior = frame[(t >= t.iloc[0] + EDGE_S) & (t <= t.iloc[-1] - EDGE_S)]
    performed = interior.theta_measured_deg
    out = {
        "tau_emg_vs_id_Nm": tracking_metrics(interior.tau_emg_Nm, interior.tau_id_Nm),
        "tau_emg_calibrated_vs_id_Nm": tracking_metrics(interior.tau_emg_calibrated_Nm, interior.tau_id_Nm),
        "tau_id_vs_true_Nm": tracking_metrics(interior.tau_id_Nm, interior.tau_true_Nm),
        "tau_emg_vs_true_Nm": tracking_metrics(interior.tau_emg_Nm, interior.tau_true_Nm),
        "tau_emg_calibrated_vs_true_Nm": tracking_metrics(interior.tau_emg_calibrated_Nm, interior.tau_true_Nm),
        "tau_emg_assisted_vs_id_Nm": tracking_metrics(interior.tau_emg_assisted_Nm, interior.tau_id_Nm),
        "tau_emg_assisted_vs_true_Nm": tracking_metrics(interior.tau_emg_assisted_Nm, interior.tau_true_Nm),
        "peak_abs_Nm": {name: float(interior[f"tau_{name}_Nm"].abs().max())
                        for name in ("orthosis_measured", "true", "id", "emg", "emg_calibrated", "emg_assisted")},
        "mean_activation": {m: float(interior[f"activation_{m}"].mean()) for m in EMG_CHANNELS},
    }
    for method in ("id", "emg", "emg_calibrated", "emg_assisted"):
        out[f"fd_{method}_vs_performed_deg"] = tracking_metrics(interior[f"theta_fd_{method}_deg"], performed)
    return out


TRACKING_R2 = 0.5
"""``tau_<method>_tracks_tau_id``: R² of τ_EMG against τ_ID of at least 0.5 in each phase (half the
variance explained: a torque estimate worth reporting)."""
FD_RMSE_DEG = 10.0
"""``<method>_fd_tracks_motion``: the forward simulation's angle RMSE within 10° of the performed motion in
each phase (about an eighth of the 80° range: the motion, not only its mean, is reproduced)."""


def seed_claims(metrics: dict, muscles: MuscleSet) -> dict:
    """The seed's five statements (§3) and two a reviewer would check (τ_EMG explains τ_ID, the EMG-driven
    forward simulation reproduces the motion; for each EMG method), evaluated on this run: true or false,
    never forced. ``muscles``: the measured muscles, whose ``is_flexor`` splits flexors from extensors."""
    one, two = metrics["phase_I"], metrics["phase_II"]
    flexors = [m for m, flexor in zip(muscles.names, muscles.is_flexor) if flexor]
    extensors = [m for m, flexor in zip(muscles.names, muscles.is_flexor) if not flexor]

    def mean(phase, names):
        return float(np.mean([phase["mean_activation"][m] for m in names]))

    return {
        "extensors_more_activated_than_flexors": all(mean(p, extensors) > mean(p, flexors) for p in (one, two)),
        "phase_II_activations_higher_than_phase_I": mean(two, EMG_CHANNELS) > mean(one, EMG_CHANNELS),
        "phase_II_human_torque_higher_than_phase_I": (two["peak_abs_Nm"]["id"] > one["peak_abs_Nm"]["id"]
                                                      and two["peak_abs_Nm"]["emg"] > one["peak_abs_Nm"]["emg"]),
        "tau_emg_closer_to_tau_id_in_phase_I": (one["tau_emg_vs_id_Nm"]["rmse"] < two["tau_emg_vs_id_Nm"]["rmse"]),
        "id_driven_fd_tracks_better_than_emg_driven": all(
            p["fd_id_vs_performed_deg"]["rmse"] < p["fd_emg_vs_performed_deg"]["rmse"] for p in (one, two)),
        **{f"tau_{method}_tracks_tau_id": all(p[f"tau_{method}_vs_id_Nm"]["r2"] >= TRACKING_R2 for p in (one, two))
           for method in ("emg", "emg_calibrated", "emg_assisted")},
        **{f"{method}_fd_tracks_motion": all(p[f"fd_{method}_vs_performed_deg"]["rmse"] <= FD_RMSE_DEG for p in (one, two))
           for method in ("emg", "emg_calibrated", "emg_assisted")},
    }


def run_emg_knee_study(scenario: EmgKneeScenario, progress=print) -> tuple[pd.DataFrame, dict, dict]:
    """The whole study (module doc): tidy table of Phases I and II, metrics with the seed's claims,
    and the wall time of each stage (s)."""
    timer = StageTimer()
    lap, stages = timer.lap, timer.stages

    subject = load_subject(scenario.knee.subject)
    muscles = true_muscles(subject, scenario.virtual_subject)
    c = scenario.calibration
    trials = [("calibration", c.phase, FlexionExtension(scenario.knee.protocol.min_flexion_deg,
                                                        scenario.knee.protocol.max_flexion_deg, c.period_s, c.cycles))]
    trials += [(f"phase_{p}", p, scenario.knee.protocol) for p in PHASES]
    recorded = []
    for index, (name, phase, protocol) in enumerate(trials):
        progress(f"virtual experiment: {name}")
        recorded.append(run_trial(scenario, name, phase, protocol, index, subject, muscles))
    lap("virtual_experiment")
    mvc = mvc_values(scenario)
    progress("pipeline: inverse dynamics and EMG chain; calibration")
    calibration_trial, *tested = recorded
    _, chain, _ = human_torques(calibration_trial, subject, scenario, mvc, None)
    calibration = calibrate_on(calibration_trial, chain, subject, scenario)
    lap("calibration")
    frames, metrics = [], {}
    for trial in tested:
        tau_id, chain, tau_emg = human_torques(trial, subject, scenario, mvc, None)
        _, chain_cal, tau_emg_cal = human_torques(trial, subject, scenario, mvc, calibration.parameters)
        assisted = assisted_torque(trial, subject, scenario, chain_cal, tau_id, calibration.parameters)
        lap("human_torques")
        progress(f"forward simulations: {trial.name}")
        fd = {"id": forward_angle(trial, subject, tau_id), "emg": forward_angle(trial, subject, tau_emg),
              "emg_calibrated": forward_angle(trial, subject, tau_emg_cal),
              "emg_assisted": forward_angle(trial, subject, assisted.torque_Nm)}
        lap("forward_simulations")
        frame = _phase_table(trial, tau_id, chain, tau_emg, tau_emg_cal, assisted, fd)
        frames.append(frame)
        metrics[trial.name] = _phase_metrics(frame)
        metrics[trial.name]["emg_assisted"] = {"adjustment": assisted.adjustment,
                                               "tracking_rmse_Nm": assisted.tracking_rmse_Nm,
                                               "frames_off_target": assisted.frames_off_target}
    metrics["claims"] = seed_claims(metrics, knee_muscles(subject, tuple(EMG_CHANNELS)))
    metrics["calibration"] = {"trial": dataclasses.asdict(c), "rmse_before_Nm": calibration.rmse_before_Nm,
                              "rmse_after_Nm": calibration.rmse_after_Nm, "evaluations": calibration.evaluations,
                              **calibration.parameters.as_dict(tuple(EMG_CHANNELS))}
    metrics["mvc_mV"] = mvc
    lap("metrics")
    return pd.concat(frames, ignore_index=True), metrics, stages


def summary_lines(metrics: dict, stages: dict) -> list[str]:
    """A short text summary of a run (printed at the end of ``hexo reproduce knee``)."""
    lines = []
    for phase in PHASES:
        m = metrics[f"phase_{phase}"]
        lines.append(
            f"Phase {phase}: τ_EMG vs τ_ID RMSE {m['tau_emg_vs_id_Nm']['rmse']:.1f} N·m (calibrated "
            f"{m['tau_emg_calibrated_vs_id_Nm']['rmse']:.1f}); vs the true torque: τ_ID "
            f"{m['tau_id_vs_true_Nm']['rmse']:.2f}, τ_EMG {m['tau_emg_vs_true_Nm']['rmse']:.1f} (calibrated "
            f"{m['tau_emg_calibrated_vs_true_Nm']['rmse']:.1f}) N·m; forward-simulation angle RMSE: ID "
            f"{m['fd_id_vs_performed_deg']['rmse']:.2f}°, EMG {m['fd_emg_vs_performed_deg']['rmse']:.1f}° "
            f"(calibrated {m['fd_emg_calibrated_vs_performed_deg']['rmse']:.1f}°); EMG-assisted: τ vs true "
            f"{m['tau_emg_assisted_vs_true_Nm']['rmse']:.2f} N·m, angle RMSE "
            f"{m['fd_emg_assisted_vs_performed_deg']['rmse']:.2f}°")
    lines += [f"claim {name}: {value}" for name, value in metrics["claims"].items()]
    lines.append("stage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in stages.items()))
    return lines


def write_reproduction(out, scenario: EmgKneeScenario, frame: pd.DataFrame, metrics: dict, stages: dict) -> None:
    """Write the study's results into ``out`` (every file atomically; figures as the seed's Figs. 3–6,
    a Meshcat HTML replay of the Phase II forward simulations; per phase, OpenSim files
    (:func:`hexo_drake.io.opensim.write_knee_frame`): ``phase_<P>_coordinates.mot`` (``knee_angle_r`` the
    measured angle, ``knee_angle_r_reference``, ``knee_angle_r_<forward simulation>``),
    ``phase_<P>_generalized_forces.sto`` (``knee_angle_r_moment`` τ_ID, ``..._true``, ``..._orthosis``,
    ``..._emg``, ``..._emg_calibrated``, ``..._emg_assisted``) and ``phase_<P>_activations.sto``)."""
    from hexo_drake.config import to_mapping
    from hexo_drake.io.opensim import write_knee_frame
    from hexo_drake.io.results import write_figure, write_json, write_table, write_yaml
    from hexo_drake.plots import emg_activation_figure, emg_angle_figure, emg_torque_figure
    from hexo_drake.visualization import knee_replay_html

    out = Path(out)
    figures = {"fig3_activations": emg_activation_figure(frame), "fig4_torques": emg_torque_figure(frame),
               "fig5_angles_phase_I": emg_angle_figure(frame, "I"), "fig6_angles_phase_II": emg_angle_figure(frame, "II")}
    write_yaml(out / "scenario.yaml", to_mapping(scenario))
    write_table(out / "timeseries.parquet", frame)
    write_json(out / "metrics.json", {**metrics, "stage_times_s": stages})
    for name, figure in figures.items():
        write_figure(out / f"{name}.png", figure)
    for phase, trial in frame.groupby("phase", sort=True):
        write_knee_frame(out, f"phase_{phase}", trial, angle="theta_measured_deg",
                         angles={"reference": "theta_ref_deg",
                                 **{c[len("theta_fd_"):-len("_deg")]: c for c in trial.columns
                                    if c.startswith("theta_fd_")}},
                         moments={"": "tau_id_Nm", "true": "tau_true_Nm", "orthosis": "tau_orthosis_measured_Nm",
                                  "emg": "tau_emg_Nm", "emg_calibrated": "tau_emg_calibrated_Nm",
                                  "emg_assisted": "tau_emg_assisted_Nm"},
                         activations={m: f"activation_{m}" for m in EMG_CHANNELS if f"activation_{m}" in trial})
    phase_two = frame[frame.phase == "II"]
    knee = scenario.knee
    knee_replay_html(load_subject(knee.subject), knee.orthosis, phase_two.time_s.to_numpy(),
                     np.radians(phase_two.theta_measured_deg.to_numpy()), out / "replay_phase_II.html",
                     knee.anthropometry)
