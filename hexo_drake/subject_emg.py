"""A researcher's own recordings: normalisation, calibration of the subject on their trials, and the knee
torque, muscle forces and activations of any recording with the calibrated subject (``hexo emg
calibrate``, ``hexo emg torque``).

Normalisation (Eq. 3's R per channel), an explicit, recorded choice (:class:`Normaliser`):

- ``"mvc"``: MVC trials given: R is each channel's largest envelope peak over them;
- ``"pseudo_mvc"`` (default without MVC trials): each channel's largest envelope peak over all the
  recordings of the visit given (same electrode placement), with a warning that says so. A per-trial
  peak drives every muscle to excitation 1 in every trial, so a flexion effort "activates" the extensors
  fully too; the peak over the visit keeps the trials' relative levels (Burden 2010, J Electromyogr
  Kinesiol 20:1023-1035, reviews such task-based normalisations);
- ``"trial_peak"``: each recording by its own peak, only on request.

The calibration (:func:`calibrate_subject`, :mod:`hexo_drake.calibration`) may refine each channel's R
and fits the goniometer zero of the visit; the result is one YAML file (:class:`EmgCalibration`, the
subject's anthropometry in its ``subject`` mapping, so :func:`hexo_drake.models.subject.load_subject`
reads it too) that :func:`recording_torque` and every command taking a subject accept.

Angles: the knee flexion of a recording comes from a kinematics file (any reader of
:func:`hexo_drake.io.kinematics.read_knee_kinematics`), from the recording itself when it carries one, or
is fixed (an isometric dynamometer test); θ̇ and θ̈ by :func:`hexo_drake.dynamics.differentiation.differentiate`
at the kinematics' own rate, then interpolated onto the EMG samples.
"""

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hexo_drake.activation import ActivationParameters
from hexo_drake.calibration import (GROUPS, PEAK_R_SCALE, CalibrationSpec, EmgModelParameters, calibrate,
                                    segment_from_chain)
from hexo_drake.config import from_mapping, read_yaml_mapping, to_mapping
from hexo_drake.dynamics.differentiation import differentiate
from hexo_drake.dynamics.inverse import KneeInverseDynamics
from hexo_drake.emg import EmgProcessing
from hexo_drake.emg_torque import emg_to_knee_torque, largest_envelope_peaks_mV
from hexo_drake.io.emg_files import emg_channels, read_emg_file
from hexo_drake.errors import HexoInputError
from hexo_drake.goniometer import relaxed_posture_offset_rad
from hexo_drake.models.subject import Subject
from hexo_drake.muscles.geometry import EMG_MUSCLES, MuscleSet, knee_muscles

NORMALISATIONS = ("mvc", "pseudo_mvc", "trial_peak")
EDGE_S = 0.5
"""Seconds of each calibration trial left out at each end (the zero-phase filters' end effects and the
activation dynamics started from rest)."""


@dataclasses.dataclass(frozen=True)
class Recording:
    """One trial: the tidy raw-EMG table (``time_s``, ``emg_<CHANNEL>_mV``), the knee flexion θ (rad),
    θ̇, θ̈ and the known external knee torque (N·m, e.g. an orthosis or dynamometer) on the EMG samples,
    and a name (the file)."""

    name: str
    emg: pd.DataFrame
    theta: np.ndarray
    thetadot: np.ndarray
    thetaddot: np.ndarray
    external_Nm: np.ndarray


def recording_of(name: str, emg: pd.DataFrame, *, time_s=None, theta_rad=None, knee_deg: float | None = None,
                 external_Nm=None) -> Recording:
    """A :class:`Recording` from an EMG table and either a knee trajectory (``time_s``, ``theta_rad``, its
    own rate; ``external_Nm`` on the same samples) or a fixed ``knee_deg`` (isometric)."""
    t_emg = emg["time_s"].to_numpy(float)
    if knee_deg is not None:
        if theta_rad is not None:
            raise HexoInputError(f"{name}: give a kinematics trajectory or a fixed knee angle, not both")
        if not 0.0 <= knee_deg <= 120.0:
            raise HexoInputError(f"{name}: knee angle {knee_deg} deg must be within the muscle model's 0-120 deg")
        zero = np.zeros_like(t_emg)
        return Recording(name, emg, np.full_like(t_emg, math.radians(knee_deg)), zero, zero.copy(), zero.copy())
    if theta_rad is None:
        raise HexoInputError(f"{name}: no knee angle: give --kinematics FILE or --knee-deg DEG")
    time_s = np.asarray(time_s, float)
    if time_s[0] > t_emg[0] + 1e-6 or time_s[-1] < t_emg[-1] - 1e-6:
        raise HexoInputError(f"{name}: the kinematics span {time_s[0]:.3f}-{time_s[-1]:.3f} s, the EMG "
                             f"{t_emg[0]:.3f}-{t_emg[-1]:.3f} s: the kinematics must cover the EMG")
    theta, thetadot, thetaddot = differentiate(time_s, np.asarray(theta_rad, float))
    external = np.zeros_like(time_s) if external_Nm is None else np.asarray(external_Nm, float)
    return Recording(name, emg, *(np.interp(t_emg, time_s, x) for x in (theta, thetadot, thetaddot, external)))


def read_recording(emg_path, *, kinematics_path=None, knee_deg: float | None = None,
                   wanted_channels: Sequence[str] = ()) -> Recording:
    """A :class:`Recording` from files: the EMG (:func:`hexo_drake.io.emg_files.read_emg_file`) and the knee
    angle from ``kinematics_path``, a fixed ``knee_deg``, or else the EMG file's own angle channel (a UCI
    .txt, a CSV with ``knee_flexion_deg``)."""
    from hexo_drake.io.kinematics import read_knee_kinematics

    emg = read_emg_file(emg_path, wanted_channels=set(wanted_channels))
    name = str(emg_path)
    if knee_deg is not None:
        return recording_of(name, emg, knee_deg=knee_deg)
    source = kinematics_path or emg_path
    try:
        kinematics = read_knee_kinematics(source)
    except HexoInputError as error:
        if kinematics_path is not None:
            raise
        raise HexoInputError(f"{emg_path}: no knee angle in the recording ({error}); give --kinematics FILE or "
                             f"--knee-deg DEG") from None
    return recording_of(name, emg, time_s=kinematics.time_s, theta_rad=kinematics.theta_rad,
                        external_Nm=kinematics.orthosis_torque_Nm)


@dataclasses.dataclass(frozen=True)
class Normaliser:
    """R per channel (mV), how it was obtained (:data:`NORMALISATIONS`) and from which recordings."""

    method: str
    r_mV: dict[str, float]
    sources: tuple[str, ...]


def normaliser(recordings: Sequence[Recording], mvc: Sequence[Recording] = (), *, trial_peak: bool = False,
               processing: EmgProcessing = EmgProcessing()) -> Normaliser:
    """The normaliser of the module doc: MVC trials when given, else the pseudo-MVC over ``recordings``
    (warned about), or for ``trial_peak`` no R (each recording by its own peak)."""
    if trial_peak:
        return Normaliser("trial_peak", {}, ())
    peaks = largest_envelope_peaks_mV([(r.name, r.emg) for r in mvc or recordings], processing)
    if mvc:
        missing = sorted({c for r in recordings for c in emg_channels(r.emg)} - set(peaks))
        if missing:
            raise HexoInputError(f"the MVC trials {[r.name for r in mvc]} have no channel {missing}")
        return Normaliser("mvc", peaks, tuple(r.name for r in mvc))
    warnings.warn(f"no MVC trials: each channel is normalised by its peak over the {len(recordings)} recording(s) "
                  f"{[r.name for r in recordings]} (a pseudo-MVC, same electrode placement assumed)", stacklevel=2)
    return Normaliser("pseudo_mvc", peaks, tuple(r.name for r in recordings))


@dataclasses.dataclass(frozen=True)
class FitReport:
    """Provenance of a calibration: trials, torque RMSE before and after (N·m), R² after, parameters on a
    bound, cost evaluations."""

    trials: list[str]
    rmse_before_Nm: float
    rmse_after_Nm: float
    r2: float
    on_bounds: list[str]
    evaluations: int


@dataclasses.dataclass(frozen=True)
class EmgModel:
    """The calibrated EMG-driven knee of one subject (the ``emg_calibration`` section of the file)."""

    muscles: list[str]
    channel_map: dict[str, str | None]
    hip_deg: float
    tendon: str
    normalisation: str
    r_mV: dict[str, float]
    alpha: dict[str, float]
    shape_factor: float
    r_scale: dict[str, float]
    fiber_length_scale: dict[str, float]
    tendon_slack_scale: dict[str, float]
    angle_offset_deg: float
    delay_s: float = 0.0
    fit: FitReport | None = None
    model: str | None = None

    def parameters(self) -> EmgModelParameters:
        return EmgModelParameters(tuple(self.alpha[m] for m in self.driven), self.shape_factor,
                                  tuple(self.r_scale[m] for m in self.driven),
                                  tuple(self.fiber_length_scale[g] for g in GROUPS),
                                  tuple(self.tendon_slack_scale[g] for g in GROUPS), self.delay_s)

    @property
    def driven(self) -> list[str]:
        return [m for m in self.muscles if self.channel_map.get(m, "") is not None]


@dataclasses.dataclass(frozen=True)
class EmgCalibration:
    """A calibrated subject file: the anthropometry (``subject``) and the calibrated model."""

    subject: Subject
    emg_calibration: EmgModel

    def save(self, path) -> None:
        from hexo_drake.io.results import write_yaml

        write_yaml(Path(path), to_mapping(self))


def load_calibration(path) -> EmgCalibration:
    """Read a calibrated subject file (``hexo emg calibrate``), strictly."""
    return from_mapping(read_yaml_mapping(path, "calibrated subject"), EmgCalibration, str(path))


def _nominal(subject: Subject, muscles: Sequence[str], hip_deg: float, model: str | None = None) -> MuscleSet:
    """The nominal knee muscles: gait2392's scaled to ``subject``, or the imported OpenSim ``model``'s own."""
    return knee_muscles(subject, tuple(muscles), hip_deg, model=model)


def calibrate_subject(subject: Subject, trials: Sequence[Recording], inverse: KneeInverseDynamics, *,
                      mvc: Sequence[Recording] = (), muscles: Sequence[str] = EMG_MUSCLES,
                      channel_map: Mapping[str, str | None] | None = None, hip_deg: float = 90.0,
                      tendon: str = "elastic", processing: EmgProcessing = EmgProcessing(),
                      activation: ActivationParameters = ActivationParameters(),
                      spec: CalibrationSpec = CalibrationSpec(fit_angle_offset=True), rate_hz: float = 100.0,
                      model: str | None = None, progress=lambda message: None) -> EmgCalibration:
    """Calibrate the subject's EMG-driven knee on ``trials`` (module doc): one visit, one goniometer zero
    (started at the relaxed-posture estimate of :mod:`hexo_drake.goniometer`); with ``model``, an imported
    OpenSim model's own muscles (``inverse`` should then be its coupled knee)."""
    if not trials:
        raise HexoInputError("calibration needs at least one trial")
    norm = normaliser(trials, mvc, processing=processing)
    nominal = _nominal(subject, muscles, hip_deg, model)
    segments, driven, channel_of_muscle = [], None, {}
    for trial in trials:
        try:
            chain = emg_to_knee_torque(trial.emg, trial.theta, nominal, knee_velocity_rad_s=trial.thetadot,
                                       channel_map=channel_map, processing=processing, activation=activation,
                                       mvc_mV=_subset(norm.r_mV, trial), tendon=tendon)
        except HexoInputError as error:
            raise _naming(trial.name, error) from None
        driven = tuple(chain.attrs["channel_of_muscle"])
        channel_of_muscle = chain.attrs["channel_of_muscle"]
        t = trial.emg["time_s"].to_numpy(float)
        if t[-1] - t[0] <= 2 * EDGE_S + 1.0:
            raise HexoInputError(f"{trial.name}: {t[-1] - t[0]:.2f} s is too short to calibrate on (needs more than "
                                 f"{2 * EDGE_S + 1.0:g} s)")
        segments.append(segment_from_chain(chain, driven, t, trial.theta, trial.thetadot, trial.thetaddot,
                                           trial.external_Nm, rate_hz, t[0] + EDGE_S, t[-1] - EDGE_S))
    driven_muscles = _nominal(subject, driven, hip_deg, model)
    _require_both_groups(", ".join(t.name for t in trials), driven_muscles)
    theta_all = np.concatenate([s.theta for s in segments])
    offset0, _ = relaxed_posture_offset_rad(theta_all, inverse, driven_muscles, tendon)
    progress(f"calibrating {len(driven_muscles.names)} muscles on {len(trials)} trial(s)")
    result = calibrate(segments, rate_hz, driven_muscles, activation, inverse, spec, tendon,
                       PEAK_R_SCALE if norm.method != "mvc" else None, {"visit": offset0})
    p = result.parameters
    full_map = {m: channel_of_muscle.get(m) for m in muscles}
    emg_model = EmgModel(
        list(muscles), full_map, hip_deg, tendon, norm.method, dict(norm.r_mV), dict(zip(driven, p.alpha)),
        p.shape_factor, dict(zip(driven, p.r_scale)), dict(zip(GROUPS, p.fiber_length_scale)),
        dict(zip(GROUPS, p.tendon_slack_scale)), math.degrees(p.angle_offset_rad["visit"]), p.delay_s,
        FitReport([t.name for t in trials], result.rmse_before_Nm, result.rmse_after_Nm, result.r2_after,
                  list(result.on_bounds), result.evaluations), model)
    return EmgCalibration(subject, emg_model)


def _subset(r_mV: Mapping[str, float], recording: Recording) -> dict[str, float] | None:
    if not r_mV:
        return None
    channels = emg_channels(recording.emg)
    missing = [c for c in channels if c not in r_mV]
    if missing:
        raise HexoInputError(f"{recording.name}: no normaliser R for channel(s) {missing} (known: {sorted(r_mV)})")
    return {c: r_mV[c] for c in channels}


def recording_torque(recording: Recording, subject: Subject, calibration: EmgModel | None = None, **options
                     ) -> pd.DataFrame:
    """``time``, ``knee_torque_Nm`` (flexion positive), ``<muscle>_force_N``, ``<muscle>_activation`` of a
    recording (:func:`_recording_torque` for the options); errors name the recording."""
    try:
        return _recording_torque(recording, subject, calibration, **options)
    except HexoInputError as error:
        raise _naming(recording.name, error) from None


def _naming(name: str, error: HexoInputError) -> HexoInputError:
    """``error`` prefixed with the recording's name, unless it names it already."""
    return error if str(error).startswith(name) else HexoInputError(f"{name}: {error}")


def _recording_torque(recording: Recording, subject: Subject, calibration: EmgModel | None = None, *,
                     normaliser_: Normaliser | None = None, muscles: Sequence[str] = EMG_MUSCLES,
                     channel_map: Mapping[str, str | None] | None = None, hip_deg: float = 90.0,
                     tendon: str = "elastic", processing: EmgProcessing = EmgProcessing(),
                     activation: ActivationParameters = ActivationParameters(), model: str | None = None
                     ) -> pd.DataFrame:
    """``time``, ``knee_torque_Nm`` (flexion positive), ``<muscle>_force_N``, ``<muscle>_activation`` of a
    recording, with the calibrated model when given (its muscles, channels, R, α, A, lengths, goniometer
    zero and OpenSim model), else the nominal model (gait2392's, or the imported ``model``'s muscles)
    normalised by ``normaliser_`` (default: the recording's own pseudo-MVC)."""
    if calibration is not None:
        c = calibration
        model = c.model
        muscle_model = c.parameters().muscles(_nominal(subject, c.driven, c.hip_deg, model))
        table = emg_to_knee_torque(recording.emg, recording.theta + math.radians(c.angle_offset_deg), muscle_model,
                                   knee_velocity_rad_s=recording.thetadot, channel_map=c.channel_map,
                                   processing=processing,
                                   activation=dataclasses.replace(activation, shape_factor=c.shape_factor),
                                   mvc_mV=_subset(c.r_mV, recording), tendon=c.tendon,
                                   excitation_scale=[c.r_scale[m] for m in c.driven], excitation_delay_s=c.delay_s)
        method = f"calibrated ({c.normalisation})"
    else:
        norm = normaliser_ or normaliser([recording], processing=processing)
        table = emg_to_knee_torque(recording.emg, recording.theta, _nominal(subject, muscles, hip_deg, model),
                                   knee_velocity_rad_s=recording.thetadot, channel_map=channel_map,
                                   processing=processing, activation=activation,
                                   mvc_mV=_subset(norm.r_mV, recording), tendon=tendon)
        method = f"uncalibrated ({norm.method})"
    names = list(table.attrs["channel_of_muscle"])
    _require_both_groups(recording.name, _nominal(subject, names, hip_deg, model))
    out = pd.DataFrame({"time": table.time_s, "knee_torque_Nm": table.tau_emg_Nm,
                        **{f"{m}_force_N": table[f"force_{m}_N"] for m in names},
                        **{f"{m}_activation": table[f"activation_{m}"] for m in names}})
    out.attrs.update(table.attrs, method=method)
    return out


def _require_both_groups(name: str, muscles: MuscleSet) -> None:
    """A knee torque from EMG needs at least one flexor and one extensor channel (Eq. 7's two sums)."""
    for group, present in (("flexor", any(muscles.is_flexor)), ("extensor", not all(muscles.is_flexor))):
        if not present:
            raise HexoInputError(f"{name}: no {group} channel among the driven muscles {list(muscles.names)}: Eq. 7 "
                                 f"needs both flexors and extensors")
