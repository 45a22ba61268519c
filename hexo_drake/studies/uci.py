"""Real EMG: the EMG-driven knee pipeline on the seated recordings of the UCI lower-limb EMG data.

The data (Sanchez et al. 2014, UCI Machine Learning Repository 278, CC BY 4.0; read by
:mod:`hexo_drake.io.uci_emg`) hold, per subject, raw surface EMG of RF, BF, VM and ST and a goniometer
knee angle of a seated knee flexion-extension, with no orthosis and no torque sensor. Per recording the
pipeline of :mod:`hexo_drake.studies.emg_knee` runs with what the data allow:

1. τ_ID by inverse dynamics (seed Eq. 2) of the measured angle (the reader's 6 Hz zero-phase
   ``knee_flexion_smooth_deg``, then the Savitzky-Golay derivatives) on the default subject of
   :mod:`hexo_drake.models.subject` scaled by gait2392 anthropometry: the dataset gives no body mass or
   height, so every subject's leg is the same ASSUMED leg, and τ_ID's scale errs with the person's;
   τ_R = 0 (no orthosis: :class:`~hexo_drake.models.seated_knee.KneeOrthosis` of zero mass).
2. τ_EMG by the EMG chain (:func:`hexo_drake.emg_torque.emg_to_knee_torque`, Eqs. 3-7), uncalibrated and
   calibrated; the data have no MVC trials, so each channel is normalised by a pseudo-MVC: its envelope
   peak over all of the subject's recordings in the folder (seated, standing and gait of subject 3N: one
   visit, one electrode placement; :mod:`hexo_drake.subject_emg`), recorded in ``metrics["r_mV"]``.
3. The forward simulation (Eq. 8) of the seated knee without orthosis (impedance gains 0, so τ_R = 0)
   driven by τ_EMG (and, as a check of the replay itself, by τ_ID) as a table, over the recording's
   interior from the measured state at its start (:data:`EDGE_S`: τ_EMG's start-up transient is left
   out); its angle against the measured one.

The missing channel. The model has the five muscles of the seed (ST, BF, VL, VM, RF); the UCI data have
no VL electrode. The default channel policy (:attr:`UciScenario.channel_map`) drives ``vas_lat_r`` from
the VM channel, the synergist substitution of EMG-driven models (vasti have closely correlated activity
in knee extension; the policy and its caveat: :mod:`hexo_drake.emg_torque`). It is an assumption, not
a measurement: it is recorded in the results (``metrics["channel_policy"]``, and the table's
``attrs``). ``channel_map={"vas_lat_r": None}`` instead leaves VL out of the model.

Calibration, leave subjects out (:func:`folds_of`). The normal-knee ("N") subjects are dealt in turn
into ``folds`` folds; fold k calibrates α, A and R (:func:`hexo_drake.calibration.calibrate`) on the
recordings of every N subject outside fold k and is evaluated on fold k's recordings, so no recording
is evaluated with parameters fitted to its own subject. The knee-abnormality ("A") recordings are
evaluated with a calibration on all N subjects (the population model applied to patients, never fitted
to them). Duplicates (:func:`hexo_drake.io.uci_emg.find_duplicates`: 2Nsen holds 1Nsen's data) are
dropped, the recording of the lower-numbered subject kept, and reported in ``metrics["dropped_duplicates"]``.

Calibration within a subject (:attr:`UciScenario.within_subject`), the protocol of EMG-driven toolboxes
(Lloyd & Besier 2003; CEINMS, Pizzolato et al. 2015: calibrated on some trials of the subject, validated on
others): each recording's interior is split at its midpoint; the model is calibrated on the first half and
evaluated on the second, which it never saw (``metrics["recordings"][name]["tau_emg_within_subject_vs_id_Nm"]``).
The UCI data hold one seated recording per subject, so the halves stand for trials.

Metrics are taken over each recording's interior, :data:`EDGE_S` away from its ends.
"""

import dataclasses
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hexo_drake.activation import ActivationParameters
from hexo_drake.calibration import (PEAK_R_SCALE, CalibrationBounds, CalibrationResult, CalibrationSpec,
                                    EmgModelParameters, Segment, calibrate, emg_model_torque, segment_from_chain)
from hexo_drake.control.impedance import ImpedanceGains
from hexo_drake.dynamics.differentiation import Differentiation, differentiate
from hexo_drake.dynamics.inverse import KneeInverseDynamics
from hexo_drake.emg import EmgProcessing, design_filters
from hexo_drake.emg_torque import (DEFAULT_CHANNEL_OF_MUSCLE, emg_to_knee_torque, largest_envelope_peaks_mV,
                                   minimum_recording_s)
from hexo_drake.errors import HexoInputError
from hexo_drake.goniometer import relaxed_posture_offset_rad
from hexo_drake.timing import StageTimer
from hexo_drake.io.uci_emg import MUSCLES as UCI_CHANNELS
from hexo_drake.io.uci_emg import SAMPLING_RATE_HZ as UCI_RATE_HZ
from hexo_drake.io.uci_emg import UciRecording, find_duplicates, read_uci_folder
from hexo_drake.metrics import tracking_metrics
from hexo_drake.models.seated_knee import KneeOrthosis, seated_knee_plant
from hexo_drake.models.subject import DEFAULT_SUBJECT, load_subject
from hexo_drake.muscles.geometry import EMG_MUSCLES, MuscleSet, knee_muscles
from hexo_drake.simulation import IntegratorConfig, SimulationDiverged
from hexo_drake.studies.knee import KneeScenario, build_knee_diagram, knee_stop, run_forward, table_human

EDGE_S = 0.5
"""Time kept out of the metrics and the calibration at each end of a recording (s): the zero-phase
filters' end effects (the 6 Hz envelope low-pass settles in ~0.16 s, :func:`minimum_recording_s`), the
Savitzky-Golay window (51 ms) and the activation dynamics started from rest, with a factor of ~3."""

_NAME = re.compile(r"^(\d+)([NA])")


def _default_channel_map() -> dict[str, str | None]:
    return {"vas_lat_r": "VM"}


@dataclasses.dataclass(frozen=True)
class UciScenario:
    """The UCI real-EMG study (module doc); every field optional in a scenario file.

    - ``subject``, ``anthropometry``: the leg of τ_ID and of the forward simulation (the dataset has no
      anthropometry: ASSUMED the default subject, Borgonovi et al.'s 84 kg / 1.77 m, gait2392-scaled).
    - ``muscles``, ``channel_map``: the model muscles (the seed's five) and the channel policy
      (:func:`hexo_drake.emg_torque.assign_channels`): default VL driven by VM (module doc).
    - ``folds``: leave-subjects-out folds over the N subjects (default 5: two held-out subjects per fold
      of the 10 distinct N subjects, five calibrations plus one on all N subjects for the A recordings);
      ``folds`` equal to the number of N subjects is leave-one-subject-out.
    - ``calibration_rate_hz``: the rate the calibration resamples envelopes, θ, θ̇ and τ_ID to
      (100 Hz resolves the 6 Hz envelope with margin; :mod:`hexo_drake.calibration`).
    - ``calibration_window_s``: seconds of each calibration recording used, from :data:`EDGE_S` on
      (None: the whole interior). Default 8 s, one to two seated cycles (their periods are 3-6 s in
      these data): on the full data the held-out τ_EMG RMSE is the same as with whole recordings (7.0
      vs 7.1 N·m mean over the N subjects) at 40 % of the calibration time.
    - ``integrator``: 1e-7 relative accuracy, tighter than the knee study's 1e-5: the replay here is
      open loop (no orthosis feedback) on an undamped pendulum for 15-40 s, which amplifies integration
      error (τ_ID replay of 5Nsen: 2.6° RMS at 1e-5, 0.24° at 1e-7, for ~1.5× the cost).
    - ``calibration``: what is fitted (:class:`hexo_drake.calibration.CalibrationSpec`): α, A, each R
      and the flexors' and extensors' l_opt and l_ts, with the R factor in
      :data:`hexo_drake.calibration.PEAK_R_SCALE`: without MVC trials each channel is normalised by its
      peak over the subject's recordings (a pseudo-MVC; here one seated recording per subject), which a
      seated unloaded extension reaches at a small fraction of its MVC. The goniometer zero is not
      fitted (it would be fitted to the held-out subject's own torque): ``extension_offset_deg``.
    - ``tendon``: ``"elastic"``, gait2392's compliant Thelen tendons: seated (hip 90°) with the knee
      near extension, a rigid tendon forces the stretch onto the hamstring fibres and their passive force
      (~37 N·m of flexion at 0°, against ~15 N·m with the compliant tendon) swamps the task's torque.
    - ``extension_offset_deg``: the knee flexion at each recording's most extended sample (the reader
      puts it at 0°, full extension, which the data cannot confirm; seated with the hip near 90°,
      hamstring tightness usually stops the knee short of it). Default ``None``: estimated per
      recording from its relaxed posture (:mod:`hexo_drake.goniometer`: the most flexed plateau moved
      onto the model's passive equilibrium), which uses no torque, so held-out recordings stay held
      out; a number sets one offset for every recording.
    - ``within_subject``: also calibrate each recording on the first half of its interior and evaluate on the
      second (module doc); default on.
    - ``recordings``: file stems to use (e.g. ``[1Nsen, 3Nsen]``; default every seated recording);
      ``max_duration_s``: each recording cut to its first seconds (short runs, tests).
    """

    subject: str = DEFAULT_SUBJECT
    anthropometry: str = "gait2392"
    muscles: tuple[str, ...] = EMG_MUSCLES
    channel_map: dict[str, str | None] = dataclasses.field(default_factory=_default_channel_map)
    processing: EmgProcessing = EmgProcessing()
    activation: ActivationParameters = ActivationParameters()
    differentiation: Differentiation = Differentiation()
    integrator: IntegratorConfig = IntegratorConfig(accuracy=1e-7)
    calibration: CalibrationSpec = CalibrationSpec(bounds=CalibrationBounds(r_scale=PEAK_R_SCALE))
    tendon: str = "elastic"
    folds: int = 5
    calibration_rate_hz: float = 100.0
    calibration_window_s: float | None = 8.0
    recordings: list[str] | None = None
    max_duration_s: float | None = None
    extension_offset_deg: float | None = None
    within_subject: bool = True

    def __post_init__(self):
        load_subject(self.subject)
        if self.folds < 2:
            raise HexoInputError(f"folds must be >= 2 (leave subjects out), got {self.folds}")
        if not self.calibration_rate_hz > 0:
            raise HexoInputError(f"calibration_rate_hz must be > 0, got {self.calibration_rate_hz}")
        for name in ("calibration_window_s", "max_duration_s"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise HexoInputError(f"{name} must be > 0 (or null), got {value}")
        try:  # the dataset's rate is fixed (1 kHz): check the band against it before reading anything
            design_filters(self.processing, UCI_RATE_HZ)
        except HexoInputError as error:
            raise HexoInputError(f"processing.bandpass_hz: {error}") from None
        if self.extension_offset_deg is not None and not 0.0 <= self.extension_offset_deg <= 45.0:
            raise HexoInputError(f"extension_offset_deg must be in [0, 45] deg, got {self.extension_offset_deg}")

    def knee(self) -> KneeScenario:
        """The seated knee without orthosis: a massless orthosis link and zero impedance gains (τ_R = 0)."""
        return KneeScenario(subject=self.subject, anthropometry=self.anthropometry,
                            orthosis=KneeOrthosis(mass_kg=0.0), impedance=ImpedanceGains(0.0, 0.0), sea=None,
                            differentiation=self.differentiation, integrator=self.integrator)


@dataclasses.dataclass
class PreparedRecording:
    """One recording through steps 1-2 (uncalibrated): the 1 kHz time base, θ, θ̇, θ̈ (rad) with the
    goniometer zero ``offset_rad`` applied, τ_ID and the EMG-chain table (``excitation_<muscle>``,
    ``activation_<muscle>``, ``tau_emg_Nm``)."""

    name: str
    subject: str
    group: str
    times: np.ndarray
    theta: np.ndarray
    thetadot: np.ndarray
    thetaddot: np.ndarray
    tau_id: np.ndarray
    chain: pd.DataFrame
    offset_rad: float

    @property
    def muscles(self) -> tuple[str, ...]:
        return tuple(self.chain.attrs["channel_of_muscle"])

    def interior(self) -> slice:
        edge = int(round(EDGE_S * (self.times.size - 1) / (self.times[-1] - self.times[0])))
        return slice(edge, self.times.size - edge)


def minimum_duration_s(scenario: UciScenario, sampling_rate_hz: float) -> float:
    """The shortest recording the study accepts: the two :data:`EDGE_S` ends plus an interior as long as
    the envelope low-pass needs to settle (:func:`hexo_drake.emg_torque.minimum_recording_s`)."""
    return 2.0 * EDGE_S + minimum_recording_s(scenario.processing, sampling_rate_hz)


def prepare(recording: UciRecording, scenario: UciScenario, inverse: KneeInverseDynamics,
            muscles: MuscleSet, r_mV: dict[str, float] | None = None) -> PreparedRecording:
    """Steps 1-2 of one recording (module doc), normalised by ``r_mV`` (the subject's pseudo-MVC; default
    the recording's own peak); any bad input is a HexoInputError naming the file."""
    data = recording.data
    if scenario.max_duration_s is not None:
        data = data[data.time_s < scenario.max_duration_s]
    duration = len(data) / recording.sampling_rate_hz
    needed = minimum_duration_s(scenario, recording.sampling_rate_hz)
    if duration < needed:
        raise HexoInputError(f"{recording.path}: {len(data)} samples ({duration:.3f} s) is shorter than the "
                             f"{needed:.3f} s the study needs (the envelope filter's settling time plus "
                             f"{EDGE_S} s kept out at each end)")
    times = data.time_s.to_numpy()
    try:
        theta, thetadot, thetaddot = differentiate(times, np.radians(data.knee_flexion_smooth_deg.to_numpy()),
                                                   scenario.differentiation)
        if scenario.extension_offset_deg is None:
            offset, _ = relaxed_posture_offset_rad(theta, inverse, muscles, scenario.tendon)
        else:
            offset = np.radians(scenario.extension_offset_deg)
        theta = theta + offset
        chain = emg_to_knee_torque(data, theta, muscles, knee_velocity_rad_s=thetadot,
                                   channel_map=scenario.channel_map, processing=scenario.processing,
                                   activation=scenario.activation, tendon=scenario.tendon,
                                   mvc_mV=r_mV)
    except HexoInputError as error:
        raise HexoInputError(f"{recording.path}: {error}") from error
    return PreparedRecording(recording.path.stem, recording.subject, recording.group, times, theta, thetadot,
                             thetaddot, inverse.torque(theta, thetadot, thetaddot), chain, float(offset))


def pseudo_mvc_mV(recordings: list[UciRecording], processing: EmgProcessing) -> dict[str, dict[str, float]]:
    """Per subject, each channel's largest envelope peak over all of that subject's ``recordings``."""
    subjects = dict.fromkeys(r.subject for r in recordings)
    return {s: largest_envelope_peaks_mV([(str(r.path), r.data) for r in recordings if r.subject == s], processing)
            for s in subjects}


def seated_recordings(data_dir, scenario: UciScenario, every: list[UciRecording] | None = None
                      ) -> tuple[list[UciRecording], dict[str, str]]:
    """The seated recordings of ``data_dir`` (or of ``every``, its recordings already read) the scenario
    selects, in subject order (N then A), without duplicates; and the dropped duplicates (stem → the
    stem kept)."""
    seated = [r for r in (every if every is not None else read_uci_folder(data_dir)) if r.task == "seated"]
    if not seated:
        raise HexoInputError(f"{data_dir}: no seated recordings (<n>Nsen.txt / <n>Asen.txt)")
    if scenario.recordings is not None:
        names = {r.path.stem for r in seated}
        unknown = [n for n in scenario.recordings if n not in names]
        if unknown:
            raise HexoInputError(f"recordings {unknown} are not seated recordings of {data_dir} ({sorted(names)})")
        seated = [r for r in seated if r.path.stem in scenario.recordings]

    def order(r):
        number, group = _NAME.match(r.path.stem).groups()
        return group != "N", int(number)

    seated.sort(key=order)
    dropped = {name: group[0] for group in find_duplicates(seated) for name in group[1:]}
    return [r for r in seated if r.path.stem not in dropped], dropped


def folds_of(subjects: list[str], folds: int) -> list[tuple[str, ...]]:
    """The N subjects dealt in turn into ``folds`` held-out groups (subject order as given)."""
    if folds > len(subjects):
        raise HexoInputError(f"folds = {folds} needs at least as many normal-knee subjects; the selection has "
                             f"{len(subjects)} ({subjects})")
    return [tuple(subjects[k::folds]) for k in range(folds)]


def calibration_segment(recording: PreparedRecording, scenario: UciScenario, stop_s: float | None = None) -> Segment:
    """The calibration data of one recording: envelopes, θ, θ̇ and τ_ID at ``calibration_rate_hz`` over
    its interior (up to ``stop_s`` if given), cut to ``calibration_window_s``."""
    start = recording.times[0] + EDGE_S
    stop = recording.times[-1] - EDGE_S if stop_s is None else stop_s
    if scenario.calibration_window_s is not None:
        stop = min(stop, start + scenario.calibration_window_s)
    chain = recording.chain.assign(time_s=recording.times)
    return segment_from_chain(chain, recording.muscles, recording.times, recording.theta, recording.thetadot,
                              recording.thetaddot, 0.0, scenario.calibration_rate_hz, start, stop)


def calibrated_torque(recording: PreparedRecording, muscles: MuscleSet, scenario: UciScenario,
                      parameters: EmgModelParameters) -> np.ndarray:
    """τ_EMG of the recording at its own rate with calibrated α, A and R factors (the envelopes of the
    uncalibrated chain, each muscle's excitation divided by its R factor)."""
    excitation = recording.chain[[f"excitation_{m}" for m in recording.muscles]].to_numpy()
    rate = (recording.times.size - 1) / (recording.times[-1] - recording.times[0])
    return emg_model_torque(excitation, rate, recording.theta, recording.thetadot, muscles, scenario.activation,
                            parameters, scenario.tendon)


def forward_angle(recording: PreparedRecording, knee: KneeScenario, subject, torque: np.ndarray
                  ) -> tuple[np.ndarray, str | None]:
    """θ̂ (rad) of the seated knee without orthosis driven by ``torque`` over the recording's interior,
    from the measured state at its start (NaN outside the interior: there τ_EMG still carries the
    filters' and the activation's start-up transients, which an open-loop replay would carry on), and
    None; or, when the open-loop replay leaves the knee's physical range (a result, not an error: the
    torque cannot hold the leg), all NaN and the divergence report."""
    inside = recording.interior()
    times = recording.times[inside] - recording.times[inside][0]
    diagram = build_knee_diagram(subject, knee, "I", table_human(times, torque[inside]))  # gains 0: phase moot
    theta = np.full(recording.times.size, np.nan)
    try:
        theta[inside] = run_forward(diagram, times, recording.theta[inside][0], recording.thetadot[inside][0],
                                    knee.integrator)["knee_state"][:, 0]
    except SimulationDiverged as diverged:
        return theta, str(diverged)
    return theta, None


def _summary(rows: list[dict]) -> dict:
    """Median, mean and sample sd of each metric over ``rows`` (per-recording metrics; a diverged forward
    simulation's NaN is left out and counted)."""
    out = {"recordings": len(rows)}
    if not rows:
        return out
    for key in ("tau_emg_vs_id_Nm", "tau_emg_calibrated_vs_id_Nm", "tau_emg_within_subject_vs_id_Nm",
                "fd_emg_vs_measured_deg", "fd_emg_calibrated_vs_measured_deg", "fd_id_vs_measured_deg"):
        if not all(key in row for row in rows):
            continue
        out[key] = {}
        for stat in ("rmse", "nrmse", "r2"):
            values = np.array([row[key][stat] for row in rows])
            values = values[np.isfinite(values)]
            out[key][stat] = {"median": float(np.median(values)) if values.size else None,
                              "mean": float(values.mean()) if values.size else None,
                              "sd": float(values.std(ddof=1)) if values.size > 1 else None}
    out["calibration_lowered_rmse"] = sum(row["tau_emg_calibrated_vs_id_Nm"]["rmse"] < row["tau_emg_vs_id_Nm"]["rmse"]
                                          for row in rows)
    out["fd_diverged"] = {m: sum(m in row["fd_diverged"] for row in rows) for m in ("id", "emg", "emg_calibrated")}
    return out


def run_uci_study(data_dir, scenario: UciScenario = UciScenario(), progress=print) -> tuple[pd.DataFrame, dict]:
    """The study (module doc) on the UCI folder ``data_dir``: a tidy table (a row per sample and
    recording) and the metrics (per recording, per fold, summary, channel policy, stage wall times).
    Everything is computed before anything is returned; bad input raises HexoInputError naming the file."""
    timer = StageTimer()
    lap, stages = timer.lap, timer.stages

    every = read_uci_folder(data_dir)
    recordings, dropped = seated_recordings(data_dir, scenario, every)
    visit_r_mV = pseudo_mvc_mV([r for r in every if r.subject in {s.subject for s in recordings}], scenario.processing)
    subject = load_subject(scenario.subject)
    knee = scenario.knee()
    inverse = KneeInverseDynamics(seated_knee_plant(subject, knee.orthosis, knee.anthropometry), knee_stop())
    model = knee_muscles(subject, scenario.muscles)
    progress(f"uci: inverse dynamics and EMG chain of {len(recordings)} seated recordings")
    prepared = [prepare(r, scenario, inverse, model, visit_r_mV[r.subject]) for r in recordings]
    muscles = knee_muscles(subject, prepared[0].muscles)  # the driven muscles (channel_map may exclude some)
    normal = list(dict.fromkeys(p.subject for p in prepared if p.group == "N"))
    held_out = folds_of(normal, scenario.folds)
    lap("inverse_dynamics_and_emg")

    plans = [(f"fold_{k}", group, tuple(s for s in normal if s not in group)) for k, group in enumerate(held_out)]
    abnormal = tuple(dict.fromkeys(p.subject for p in prepared if p.group == "A"))
    if abnormal:
        plans.append(("all_normal", abnormal, tuple(normal)))
    fold_of, calibrations, fold_metrics = {}, {}, {}
    for name, evaluated, calibrated_on in plans:
        progress(f"uci: calibration {name} on {', '.join(calibrated_on)}")
        started = time.perf_counter()
        segments = [calibration_segment(p, scenario) for p in prepared if p.subject in calibrated_on]
        result: CalibrationResult = calibrate(segments, scenario.calibration_rate_hz, muscles, scenario.activation,
                                              inverse, scenario.calibration, scenario.tendon)
        calibrations[name] = result.parameters
        fold_of.update(dict.fromkeys(evaluated, name))
        fold_metrics[name] = {"calibrated_on": list(calibrated_on), "evaluated_on": list(evaluated),
                              "calibration_samples": int(sum(s.theta.size for s in segments)),
                              "rmse_before_Nm": result.rmse_before_Nm, "rmse_after_Nm": result.rmse_after_Nm,
                              "r2_after": result.r2_after, "on_bounds": list(result.on_bounds),
                              "evaluations": result.evaluations, "wall_time_s": time.perf_counter() - started,
                              **result.parameters.as_dict(muscles.names)}
    lap("calibration")
    within = {}
    if scenario.within_subject:
        for p in prepared:
            progress(f"uci: {p.name}: calibration within the subject (first half) and its second half")
            inside = p.interior()
            middle = inside.start + (inside.stop - inside.start) // 2
            result = calibrate([calibration_segment(p, scenario, stop_s=p.times[middle])], scenario.calibration_rate_hz,
                               muscles, scenario.activation, inverse, scenario.calibration, scenario.tendon)
            second = slice(middle, inside.stop)
            torque = calibrated_torque(p, muscles, scenario, result.parameters)
            within[p.name] = {"tau_emg_within_subject_vs_id_Nm": tracking_metrics(torque[second], p.tau_id[second]),
                              "within_subject_calibration": {"calibrated_until_s": float(p.times[middle] - p.times[0]),
                                                             "r2_after": result.r2_after,
                                                             "on_bounds": list(result.on_bounds)}}
        lap("calibration_within_subject")

    frames, per_recording = [], {}
    for p in prepared:
        progress(f"uci: {p.name}: calibrated τ_EMG and forward simulations")
        fold = fold_of[p.subject]
        tau_emg = p.chain.tau_emg_Nm.to_numpy()
        tau_cal = calibrated_torque(p, muscles, scenario, calibrations[fold])
        replays = {method: forward_angle(p, knee, subject, torque)
                   for method, torque in (("id", p.tau_id), ("emg", tau_emg), ("emg_calibrated", tau_cal))}
        fd = {method: np.degrees(theta) for method, (theta, _) in replays.items()}
        theta_deg = np.degrees(p.theta)
        inside = p.interior()
        per_recording[p.name] = {
            "subject": p.subject, "group": p.group, "fold": fold,
            "duration_s": float(p.times[-1] - p.times[0]),
            "goniometer_offset_deg": float(np.degrees(p.offset_rad)),
            "tau_emg_vs_id_Nm": tracking_metrics(tau_emg[inside], p.tau_id[inside]),
            "tau_emg_calibrated_vs_id_Nm": tracking_metrics(tau_cal[inside], p.tau_id[inside]),
            **{f"fd_{m}_vs_measured_deg": tracking_metrics(fd[m][inside], theta_deg[inside]) for m in fd},
            "fd_diverged": {m: report for m, (_, report) in replays.items() if report},
            "peak_abs_Nm": {"id": float(np.abs(p.tau_id[inside]).max()), "emg": float(np.abs(tau_emg[inside]).max()),
                            "emg_calibrated": float(np.abs(tau_cal[inside]).max())},
            "r_mV": p.chain.attrs["r_mV"],
            **within.get(p.name, {}),
        }
        frame = pd.DataFrame({"recording": p.name, "subject": p.subject, "group": p.group, "fold": fold,
                              "time_s": p.times, "theta_measured_deg": theta_deg, "tau_id_Nm": p.tau_id,
                              "tau_emg_Nm": tau_emg, "tau_emg_calibrated_Nm": tau_cal,
                              **{f"theta_fd_{m}_deg": v for m, v in fd.items()},
                              **{f"activation_{m}": p.chain[f"activation_{m}"].to_numpy() for m in p.muscles}})
        frames.append(frame)
        lap("calibrated_torque_and_forward_simulations")

    channel_of_muscle = prepared[0].chain.attrs["channel_of_muscle"]
    missing = [DEFAULT_CHANNEL_OF_MUSCLE[m] for m in scenario.muscles
               if DEFAULT_CHANNEL_OF_MUSCLE.get(m) is not None and DEFAULT_CHANNEL_OF_MUSCLE[m] not in UCI_CHANNELS]
    policy = {"recorded_channels": list(UCI_CHANNELS), "missing_channels": missing,
              "channel_map": dict(scenario.channel_map), "channel_of_muscle": channel_of_muscle,
              "excluded_muscles": prepared[0].chain.attrs["excluded_muscles"],
              "note": "a model muscle whose electrode is missing is driven by the channel channel_map names "
                      "(synergist substitution) or left out of the model (None); an assumption, not a measurement"}
    rows = list(per_recording.values())
    metrics = {
        "dataset": "UCI EMG dataset in Lower Limb (Sanchez et al. 2014), seated recordings",
        "subject": scenario.subject, "channel_policy": policy, "dropped_duplicates": dropped,
        "edge_s": EDGE_S, "recordings": per_recording, "folds": fold_metrics,
        "normalisation": {"method": "pseudo_mvc", "r_mV": visit_r_mV,
                          "note": "each channel's envelope peak over all of the subject's recordings"},
        "summary": {"held_out_normal": _summary([r for r in rows if r["group"] == "N"]),
                    "abnormal": _summary([r for r in rows if r["group"] == "A"])},
    }
    table = pd.concat(frames, ignore_index=True)
    table.attrs["channel_of_muscle"] = channel_of_muscle
    lap("metrics")
    metrics["runtime_s"] = {**stages, "total": sum(stages.values())}
    return table, metrics


def summary_lines(metrics: dict) -> list[str]:
    """A short text summary of a run (printed at the end of ``hexo reproduce uci``)."""
    policy = metrics["channel_policy"]
    lines = [f"channels {policy['recorded_channels']}, missing {policy['missing_channels']}: muscles driven by "
             f"{policy['channel_of_muscle']}, excluded {policy['excluded_muscles']}"]
    if metrics["dropped_duplicates"]:
        lines.append(f"dropped duplicates (same data): {metrics['dropped_duplicates']}")
    for group, label in (("held_out_normal", "normal knees, held-out subjects"),
                         ("abnormal", "knee abnormality, calibrated on all normal subjects")):
        s = metrics["summary"][group]
        if not s["recordings"]:
            continue

        def stat(key, name, digits):
            m = s[key][name]
            if m["median"] is None:
                return "n/a"
            return f"median {m['median']:.{digits}f} (mean {m['mean']:.{digits}f}" + (
                f" ± {m['sd']:.{digits}f})" if m["sd"] is not None else ")")

        lines.append(
            f"{label} ({s['recordings']}): τ_EMG vs τ_ID RMSE {stat('tau_emg_vs_id_Nm', 'rmse', 1)} → "
            f"calibrated {stat('tau_emg_calibrated_vs_id_Nm', 'rmse', 1)} N·m (lower in "
            f"{s['calibration_lowered_rmse']}), R² {stat('tau_emg_vs_id_Nm', 'r2', 1)} → "
            f"{stat('tau_emg_calibrated_vs_id_Nm', 'r2', 1)}; forward-simulation angle RMSE: EMG "
            f"{stat('fd_emg_vs_measured_deg', 'rmse', 1)}° → calibrated "
            f"{stat('fd_emg_calibrated_vs_measured_deg', 'rmse', 1)}°, ID replay {stat('fd_id_vs_measured_deg', 'rmse', 2)}°"
            f"; open-loop replays that left the knee's range: {s['fd_diverged']}")
        if "tau_emg_within_subject_vs_id_Nm" in s:
            lines.append(f"  calibrated within the subject (first half of each recording, evaluated on the second): "
                         f"τ_EMG vs τ_ID RMSE {stat('tau_emg_within_subject_vs_id_Nm', 'rmse', 1)} N·m, R² "
                         f"{stat('tau_emg_within_subject_vs_id_Nm', 'r2', 2)}")
    lines.append("stage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in metrics["runtime_s"].items()))
    return lines


def write_uci_results(out, scenario: UciScenario, table: pd.DataFrame, metrics: dict) -> None:
    """Write the study's results into ``out``: ``scenario.yaml``, ``timeseries.parquet``, ``metrics.json``
    and ``uci_r2_and_example.png`` (:func:`hexo_drake.plots.uci_figure`), and per recording the OpenSim
    files of :func:`hexo_drake.io.opensim.write_knee_frame` (``<recording>_coordinates.mot``,
    ``_generalized_forces.sto``: τ_ID, ``_emg``, ``_emg_calibrated``; ``_activations.sto``); the figure is
    drawn before anything is written, every file is written atomically."""
    from hexo_drake.config import to_mapping
    from hexo_drake.io.opensim import write_knee_frame
    from hexo_drake.io.results import write_figure, write_json, write_table, write_yaml
    from hexo_drake.plots import uci_figure

    out = Path(out)
    figure = uci_figure(table, metrics)
    write_yaml(out / "scenario.yaml", to_mapping(scenario))
    write_table(out / "timeseries.parquet", table)
    write_json(out / "metrics.json", metrics)
    write_figure(out / "uci_r2_and_example.png", figure)
    for recording, trial in table.groupby("recording", sort=True):
        write_knee_frame(out, Path(str(recording)).stem, trial, angle="theta_measured_deg",
                         angles={c[len("theta_fd_"):-len("_deg")]: c for c in trial.columns if c.startswith("theta_fd_")},
                         moments={"": "tau_id_Nm", "emg": "tau_emg_Nm", "emg_calibrated": "tau_emg_calibrated_Nm"},
                         activations={c[len("activation_"):]: c for c in trial.columns if c.startswith("activation_")
                                      and trial[c].notna().all()})
