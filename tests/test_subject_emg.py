"""A user's own recordings (hexo_drake.subject_emg, hexo_drake.goniometer): normalisation, the isometric sign
test, the calibrated subject file, ``hexo emg torque`` / ``hexo emg calibrate``."""

import math
import warnings

import numpy as np
import pandas as pd
import pytest

from hexo_drake.cli import main
from hexo_drake.dynamics.inverse import KneeInverseDynamics
from hexo_drake.errors import HexoInputError
from hexo_drake.goniometer import passive_equilibrium_rad, relaxed_posture_offset_rad
from hexo_drake.models.seated_knee import KneeOrthosis, seated_knee_plant
from hexo_drake.models.subject import load_subject
from hexo_drake.models.virtual_subject import VirtualSubjectConfig, flexion_extension_recording, synthesize_emg
from hexo_drake.muscles.geometry import EMG_MUSCLES, knee_muscles
from hexo_drake.muscles.hill import HillModel
from hexo_drake.studies.knee import knee_stop
from hexo_drake.subject_emg import (load_calibration, normaliser, recording_of, recording_torque)

SUBJECT = load_subject("borgonovi2021")
INVERSE = KneeInverseDynamics(seated_knee_plant(SUBJECT, KneeOrthosis(mass_kg=0.0)), knee_stop())
FLEXORS = ("semiten_r", "bifemlh_r")


def _isometric_effort(kind: str, trial: int, duration_s=6.0) -> pd.DataFrame:
    """Synthetic sEMG of a dynamometer effort: the agonists ramp to 40 % and hold, the antagonists co-contract
    at 5 % (Borgonovi et al.'s five muscles, the virtual subject's electrodes)."""
    times = np.arange(0.0, duration_s, 0.005)
    ramp = np.clip(times / 1.0, 0, 1) * np.clip((duration_s - times) / 1.0, 0, 1)
    agonist = [m in FLEXORS if kind == "flexion" else m not in FLEXORS for m in EMG_MUSCLES]
    excitation = np.column_stack([0.4 * ramp if a else 0.05 + 0 * ramp for a in agonist])
    return synthesize_emg(times, excitation, EMG_MUSCLES, VirtualSubjectConfig(), trial)


def test_isometric_efforts_have_the_right_sign_before_calibration():
    """At 60° on a dynamometer, flexion efforts give flexion (positive) torque and extension efforts
    extension torque, with the pseudo-MVC over the visit and no calibration; a per-trial peak instead
    drives the co-contracting antagonists to excitation 1 too and loses the flexion effort's sign."""
    efforts = {kind: recording_of(kind, _isometric_effort(kind, i), knee_deg=60.0)
               for i, kind in enumerate(("flexion", "extension"))}
    with pytest.warns(UserWarning, match="pseudo-MVC"):
        visit = normaliser(list(efforts.values()))
    middle = slice(2 * 2000, 4 * 2000)  # the held plateau (2 kHz)
    torque = {k: recording_torque(r, SUBJECT, normaliser_=visit).knee_torque_Nm.to_numpy()[middle].mean()
              for k, r in efforts.items()}
    assert torque["flexion"] > 5.0 and torque["extension"] < -5.0
    per_trial = recording_torque(efforts["flexion"], SUBJECT, normaliser_=normaliser([], trial_peak=True))
    assert per_trial.knee_torque_Nm.to_numpy()[middle].mean() < 0.0  # the failure the pseudo-MVC avoids


def test_passive_equilibrium_balances_gravity_and_the_passive_muscles():
    muscles = knee_muscles(SUBJECT)
    theta = passive_equilibrium_rad(INVERSE, muscles)
    passive = HillModel(muscles, "elastic").evaluate(np.zeros(5), theta, 0.0)[0]
    assert INVERSE.torque(np.array([theta]), np.zeros(1), np.zeros(1))[0] == pytest.approx(passive, abs=0.05)
    assert 60.0 < math.degrees(theta) < 110.0  # a relaxed seated leg hangs near vertical


def test_relaxed_posture_offset_moves_the_flexed_plateau_onto_the_equilibrium():
    muscles = knee_muscles(SUBJECT)
    eq = passive_equilibrium_rad(INVERSE, muscles)
    t = np.linspace(0, 20, 4000)
    theta = np.radians(30.0) * (1 - np.cos(2 * np.pi * t / 5)) + (eq - np.radians(60.0 + 20.0))  # plateau at eq - 20°
    offset, clipped = relaxed_posture_offset_rad(theta - theta.min(), INVERSE, muscles)
    assert not clipped
    flexed = np.percentile(theta - theta.min(), 95) + offset
    assert flexed == pytest.approx(eq, abs=1e-9)
    offset, clipped = relaxed_posture_offset_rad(np.radians(np.linspace(0, 120, 100)), INVERSE, muscles)
    assert clipped and offset == 0.0


def test_cli_torque_calibrate_and_torque_again(tmp_path, capsys):
    """``hexo emg torque`` writes the documented columns; ``hexo emg calibrate`` writes a subject file that
    --calibration and --subject accept; the calibrated torque of the calibration trial is closer to τ_ID."""
    trial = tmp_path / "trial.csv"
    flexion_extension_recording(10.0, trial=7).to_csv(trial, index=False)
    out = tmp_path / "torque.csv"
    assert main(["emg", "torque", str(trial), "--out", str(out)]) == 0
    table = pd.read_csv(out)
    assert list(table.columns[:2]) == ["time", "knee_torque_Nm"]
    assert {f"{m}_force_N" for m in EMG_MUSCLES} | {f"{m}_activation" for m in EMG_MUSCLES} <= set(table.columns)
    calibrated = tmp_path / "me.yaml"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["emg", "calibrate", str(trial), "--out", str(calibrated)]) == 0
    model = load_calibration(calibrated)
    assert model.emg_calibration.fit.rmse_after_Nm < model.emg_calibration.fit.rmse_before_Nm
    assert load_subject(calibrated).mass_kg == SUBJECT.mass_kg
    again = tmp_path / "torque_calibrated.csv"
    assert main(["emg", "torque", str(trial), "--calibration", str(calibrated), "--out", str(again)]) == 0
    assert "calibrated (pseudo_mvc)" in capsys.readouterr().out


def test_bad_inputs_name_the_file(tmp_path, capsys):
    emg = _isometric_effort("flexion", 0, duration_s=3.0)
    no_angle = tmp_path / "no_angle.csv"
    emg.to_csv(no_angle, index=False)
    assert main(["emg", "torque", str(no_angle), "--out", str(tmp_path / "x.csv")]) == 2
    assert "no_angle.csv" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
    flexors_only = tmp_path / "flexors.csv"
    emg[["time_s", "emg_ST_mV", "emg_BF_mV"]].to_csv(flexors_only, index=False)
    assert main(["emg", "torque", str(flexors_only), "--knee-deg", "60", "--out", str(tmp_path / "y.csv")]) == 2
    err = capsys.readouterr().err
    assert "vas_lat_r" in err and "channel" in err
    assert main(["emg", "torque", str(flexors_only), "--knee-deg", "60", "--channel-map", "VL=none,VM=none,RF=none",
                 "--out", str(tmp_path / "y.csv")]) == 2
    assert "flexors.csv: no extensor" in capsys.readouterr().err
    with pytest.raises(HexoInputError, match="0-120"):
        recording_of("r", emg, knee_deg=150.0)


def test_an_imported_model_gives_its_own_muscles_to_the_emg_torque():
    """With ``model``, the forces are the imported OpenSim model's own muscles (unscaled gait2392 here) at the
    recording's activations: Eqs. 4-7 evaluated independently on ``knee_muscles(model=...)``; they differ from
    the subject-scaled muscles', so the model is really used."""
    model = "gait2392_knee_seated"
    effort = recording_of("extension", _isometric_effort("extension", 3), knee_deg=60.0)
    with pytest.warns(UserWarning, match="pseudo-MVC"):
        visit = normaliser([effort])
    imported = recording_torque(effort, SUBJECT, normaliser_=visit, model=model)
    scaled = recording_torque(effort, SUBJECT, normaliser_=visit)
    k = 3 * 2000  # the held plateau
    activation = np.array([imported[f"{m}_activation"].to_numpy()[k] for m in EMG_MUSCLES])
    _, force, _ = HillModel(knee_muscles(SUBJECT, model=model), "elastic").evaluate(activation, math.radians(60.0), 0.0)
    np.testing.assert_allclose([imported[f"{m}_force_N"].to_numpy()[k] for m in EMG_MUSCLES], force, rtol=1e-6)
    assert abs(imported.knee_torque_Nm[k] - scaled.knee_torque_Nm[k]) > 1.0
