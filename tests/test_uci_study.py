"""The UCI real-EMG study (hexo_drake.studies.uci): a short leave-subjects-out run on three normal-knee
subjects, the missing-VL channel policy, held-out calibration, results files, and bad input."""

import shutil

import numpy as np
import pytest
import yaml

from hexo_drake.config import from_mapping, to_mapping
from hexo_drake.errors import HexoInputError
from hexo_drake.io.uci_emg import read_uci_emg
from hexo_drake.models.subject import load_subject
from hexo_drake.models.seated_knee import seated_knee_plant
from hexo_drake.dynamics.inverse import KneeInverseDynamics
from hexo_drake.muscles.geometry import knee_muscles
from hexo_drake.studies.knee import knee_stop
from hexo_drake.studies.uci import (EDGE_S, UciScenario, minimum_duration_s, prepare, run_uci_study,
                                    summary_lines, write_uci_results)

SHORT = UciScenario(recordings=["1Nsen", "3Nsen", "4Nsen"], folds=3, max_duration_s=6.0, calibration_window_s=4.0)


@pytest.fixture(scope="module")
def folder(shared_dir):
    return shared_dir / "data" / "uci_lower_limb_emg"


@pytest.fixture(scope="module")
def short_run(folder):
    messages = []
    table, metrics = run_uci_study(folder, SHORT, progress=messages.append)
    return table, metrics, messages


def test_missing_vl_is_driven_by_vm_and_recorded(short_run):
    table, metrics, _ = short_run
    policy = metrics["channel_policy"]
    assert policy["recorded_channels"] == ["RF", "BF", "VM", "ST"]
    assert policy["missing_channels"] == ["VL"]
    assert policy["channel_of_muscle"] == {"semiten_r": "ST", "bifemlh_r": "BF", "vas_lat_r": "VM",
                                           "vas_med_r": "VM", "rect_fem_r": "RF"}
    assert table.attrs["channel_of_muscle"] == policy["channel_of_muscle"]
    # Same channel, same activation dynamics and Eq. 3: the two vasti carry the identical activation.
    np.testing.assert_array_equal(table.activation_vas_lat_r, table.activation_vas_med_r)
    assert table.activation_vas_med_r.max() > 0.1


def test_exclusion_policy_leaves_vl_out(folder):
    subject = load_subject(SHORT.subject)
    knee = SHORT.knee()
    inverse = KneeInverseDynamics(seated_knee_plant(subject, knee.orthosis, knee.anthropometry), knee_stop())
    scenario = UciScenario(channel_map={"vas_lat_r": None}, max_duration_s=3.0)
    prepared = prepare(read_uci_emg(folder / "3Nsen.txt"), scenario, inverse, knee_muscles(subject))
    assert prepared.muscles == ("semiten_r", "bifemlh_r", "vas_med_r", "rect_fem_r")
    assert prepared.chain.attrs["excluded_muscles"] == ["vas_lat_r"]


def test_folds_leave_subjects_out(short_run):
    _, metrics, _ = short_run
    assert set(metrics["folds"]) == {"fold_0", "fold_1", "fold_2"}  # no A recordings selected
    for name, recording in metrics["recordings"].items():
        fold = metrics["folds"][recording["fold"]]
        assert fold["evaluated_on"] == [recording["subject"]]
        assert recording["subject"] not in fold["calibrated_on"]
        assert len(fold["calibrated_on"]) == 2
        # calibration_window_s of each of the two other subjects at calibration_rate_hz
        assert fold["calibration_samples"] == 2 * round(SHORT.calibration_window_s * SHORT.calibration_rate_hz)


def test_held_out_calibration_lowers_the_error_against_tau_id(short_run):
    """True on this real data (and in the full run, all 15 recordings): calibration on other subjects
    lowers RMSE (so raises R²) against τ_ID on the held-out one. R² stays below 0 (τ_EMG worse than
    τ_ID's own mean): a finding of the study, not asserted either way."""
    _, metrics, _ = short_run
    for name, recording in metrics["recordings"].items():
        before, after = recording["tau_emg_vs_id_Nm"], recording["tau_emg_calibrated_vs_id_Nm"]
        assert after["rmse"] < before["rmse"], name
        assert after["r2"] > before["r2"], name
        fold = metrics["folds"][recording["fold"]]
        assert fold["rmse_after_Nm"] < fold["rmse_before_Nm"]
    assert metrics["summary"]["held_out_normal"]["calibration_lowered_rmse"] == 3
    assert metrics["summary"]["abnormal"] == {"recordings": 0}


def test_within_subject_calibration_is_judged_on_the_half_it_never_saw(short_run):
    """Calibrated on the first half of each recording's interior, evaluated on the second: the calibration
    ends at the midpoint, and lowers the error of the unseen half against τ_ID from the uncalibrated model's
    (whose RMSE over the whole interior is ~10-20 N·m on these data: the pseudo-MVC drives the strong
    gait2392 muscles far beyond an unloaded extension's torque)."""
    table, metrics, _ = short_run
    for name, recording in metrics["recordings"].items():
        within = recording["within_subject_calibration"]
        interior = recording["duration_s"] - 2 * EDGE_S
        assert within["calibrated_until_s"] == pytest.approx(EDGE_S + interior / 2, abs=2e-3), name
        part = table[table.recording == name]
        second = part[(part.time_s >= part.time_s.iloc[0] + within["calibrated_until_s"])
                      & (part.time_s <= part.time_s.iloc[-1] - EDGE_S)]
        uncalibrated = np.sqrt(np.mean((second.tau_emg_Nm - second.tau_id_Nm) ** 2))
        assert recording["tau_emg_within_subject_vs_id_Nm"]["rmse"] < uncalibrated, name
    assert "tau_emg_within_subject_vs_id_Nm" in metrics["summary"]["held_out_normal"]


def test_no_orthosis_forward_replay_of_tau_id_reproduces_the_angle(short_run):
    """τ_R = 0 and τ_ID of the measured angle: replaying τ_ID on the same leg must give back the angle.
    Open loop and undamped, it drifts by integration and differentiation error only; 1° RMS over
    5 s is a loose bound on that (measured ~0.05°), far below the EMG-driven errors."""
    table, metrics, _ = short_run
    for name, recording in metrics["recordings"].items():
        assert recording["fd_id_vs_measured_deg"]["rmse"] < 1.0, name
        assert recording["fd_emg_vs_measured_deg"]["rmse"] > recording["fd_id_vs_measured_deg"]["rmse"]
        part = table[table.recording == name]
        edge = int(EDGE_S * 1000)
        assert part.theta_fd_emg_deg.iloc[:edge].isna().all() and part.theta_fd_emg_deg.iloc[edge:-edge].notna().all()
        assert part.time_s.iloc[-1] < SHORT.max_duration_s


def test_results_written_and_scenario_round_trips(short_run, tmp_path):
    table, metrics, messages = short_run
    write_uci_results(tmp_path, SHORT, table, metrics)
    names = {p.name for p in tmp_path.iterdir()}
    assert {n for n in names if not n.endswith((".mot", ".sto"))} == {"scenario.yaml", "timeseries.parquet",
                                                                     "metrics.json", "uci_r2_and_example.png"}
    for recording in table.recording.unique():  # the OpenSim files (read by OpenSim in test_opensim_io)
        stem = recording.rsplit(".", 1)[0]
        assert {f"{stem}_coordinates.mot", f"{stem}_generalized_forces.sto", f"{stem}_activations.sto"} <= names
    raw = yaml.safe_load((tmp_path / "scenario.yaml").read_text())
    assert from_mapping(raw, UciScenario, "scenario.yaml") == SHORT
    assert to_mapping(SHORT)["channel_map"] == {"vas_lat_r": "VM"}
    lines = summary_lines(metrics)
    assert "missing ['VL']" in lines[0] and any("held-out" in line for line in lines)


def test_duplicate_recording_is_dropped(folder):
    scenario = UciScenario(recordings=["1Nsen", "2Nsen", "3Nsen"], folds=2, max_duration_s=3.0,
                           calibration_window_s=1.0)
    _, metrics = run_uci_study(folder, scenario, progress=lambda m: None)
    assert metrics["dropped_duplicates"] == {"2Nsen": "1Nsen"}
    assert sorted(metrics["recordings"]) == ["1Nsen", "3Nsen"]


def _copy(folder, tmp_path, name, rows=None):
    target = tmp_path / f"{name}.txt"
    if rows is None:
        shutil.copy(folder / f"{name}.txt", target)
    else:
        lines = (folder / f"{name}.txt").read_text(encoding="latin-1").splitlines()
        header = next(i for i, line in enumerate(lines) if line[:1].isdigit() or line[:1] == "-")
        target.write_text("\n".join(lines[:header + rows]) + "\n", encoding="latin-1")
    return target


def test_folder_without_seated_recordings(folder, tmp_path):
    _copy(folder, tmp_path, "3Nmar")
    _copy(folder, tmp_path, "3Npie")
    with pytest.raises(HexoInputError, match="no seated recordings"):
        run_uci_study(tmp_path, UciScenario(), progress=lambda m: None)


def test_recording_shorter_than_the_filters_need_names_the_file(folder, tmp_path):
    _copy(folder, tmp_path, "1Nsen")
    short = _copy(folder, tmp_path, "3Nsen", rows=800)
    assert minimum_duration_s(UciScenario(), 1000.0) > 0.8
    messages = []
    with pytest.raises(HexoInputError, match=rf"{short.name}.*shorter than"):
        run_uci_study(tmp_path, UciScenario(folds=2), progress=messages.append)
    assert not any("calibration" in m for m in messages)  # checked before any calibration


def test_channels_not_matching_the_model_name_the_file(folder):
    with pytest.raises(HexoInputError, match=r"1Nsen\.txt.*'vas_lat_r' has no EMG channel"):
        run_uci_study(folder, UciScenario(recordings=["1Nsen", "3Nsen"], folds=2, channel_map={}),
                      progress=lambda m: None)
    with pytest.raises(HexoInputError, match=r"1Nsen\.txt.*'VL' is not an EMG channel"):
        run_uci_study(folder, UciScenario(recordings=["1Nsen", "3Nsen"], folds=2, channel_map={"vas_lat_r": "VL"}),
                      progress=lambda m: None)


def test_bad_selection(folder):
    with pytest.raises(HexoInputError, match="folds = 3 needs at least"):
        run_uci_study(folder, UciScenario(recordings=["1Nsen", "3Nsen"], folds=3, max_duration_s=2.0),
                      progress=lambda m: None)
    with pytest.raises(HexoInputError, match="not seated recordings"):
        run_uci_study(folder, UciScenario(recordings=["3Nmar"]), progress=lambda m: None)
    with pytest.raises(HexoInputError, match="folds must be >= 2"):
        UciScenario(folds=1)


def test_extension_offset_shifts_the_angle_and_the_gravity_torque(folder):
    """Moving the most extended sample from 0° to 20° of flexion shifts every θ by 20° and changes τ_ID
    by exactly the gravity-moment difference G(θ) − G(θ + 20°) (θ̇, θ̈ are unchanged; no orthosis)."""
    subject = load_subject("borgonovi2021")
    base = UciScenario(max_duration_s=3.0, extension_offset_deg=0.0)
    inverse = KneeInverseDynamics(seated_knee_plant(subject, base.knee().orthosis), knee_stop())
    recording = read_uci_emg(folder / "3Nsen.txt")
    a = prepare(recording, base, inverse, knee_muscles(subject))
    b = prepare(recording, UciScenario(max_duration_s=3.0, extension_offset_deg=20.0), inverse, knee_muscles(subject))
    np.testing.assert_allclose(b.theta - a.theta, np.radians(20.0), atol=1e-12)
    np.testing.assert_allclose(b.tau_id - a.tau_id, inverse.gravity_torque(a.theta) - inverse.gravity_torque(b.theta),
                               atol=1e-9)
    with pytest.raises(HexoInputError, match="extension_offset_deg"):
        UciScenario(extension_offset_deg=-5.0)


def test_default_goniometer_zero_is_the_relaxed_posture_rule(folder):
    """Without extension_offset_deg each recording's zero comes from its own angle (hexo_drake.goniometer):
    the most flexed plateau lands on the model's passive equilibrium, whatever the logger's zero was."""
    from hexo_drake.goniometer import REST_PERCENTILE, passive_equilibrium_rad

    subject = load_subject("borgonovi2021")
    scenario = UciScenario(max_duration_s=8.0)
    inverse = KneeInverseDynamics(seated_knee_plant(subject, scenario.knee().orthosis), knee_stop())
    muscles = knee_muscles(subject)
    for name in ("1Nsen", "4Nsen"):
        prepared = prepare(read_uci_emg(folder / f"{name}.txt"), scenario, inverse, muscles)
        assert 0.0 < prepared.offset_rad < np.radians(45.0)
        assert np.percentile(prepared.theta, REST_PERCENTILE) == pytest.approx(
            passive_equilibrium_rad(inverse, muscles, scenario.tendon), abs=1e-9)
