"""OpenSim's own readers on every .sto/.mot hexo writes (the opensim extra)."""

import numpy as np
import pandas as pd
import pytest

from hexo_drake.cli import main
from hexo_drake.io.kinematics import read_knee_kinematics, read_opensim_table, write_mot
from hexo_drake.io.opensim import (GROUND_REACTION_SUFFIXES, write_ground_reactions, write_knee_coordinates,
                                   write_knee_moments, write_muscle_table)

opensim = pytest.importorskip("opensim")


def read_with_opensim(path):
    """(column labels, time, data, inDegrees) as OpenSim reads ``path``: TimeSeriesTable and Storage."""
    table = opensim.TimeSeriesTable(str(path))
    labels = list(table.getColumnLabels())
    time = np.array(table.getIndependentColumn())
    data = np.column_stack([table.getDependentColumn(label).to_numpy() for label in labels])
    storage = opensim.Storage(str(path))
    if np.isfinite(data).all():  # the older Storage stops at a NaN; TimeSeriesTable reads it
        assert storage.getSize() == len(time)
    return labels, time, data, storage.isInDegrees()


def test_opensim_reads_the_knee_files_with_its_names_signs_and_units(tmp_path):
    t = np.linspace(0, 1, 11)
    theta = 60 + 30 * np.sin(t)
    write_knee_coordinates(tmp_path / "c.mot", t, {"": theta, "fd": theta + 1})
    labels, time, data, degrees = read_with_opensim(tmp_path / "c.mot")
    assert labels == ["knee_angle_r", "knee_angle_r_fd"] and degrees
    np.testing.assert_allclose(time, t)
    np.testing.assert_allclose(data[:, 0], -theta)  # OpenSim: flexion negative
    np.testing.assert_allclose(np.degrees(read_knee_kinematics(tmp_path / "c.mot").theta_rad), theta)
    write_knee_moments(tmp_path / "m.sto", t, {"": 5 * np.ones_like(t)})
    labels, _, data, degrees = read_with_opensim(tmp_path / "m.sto")
    assert labels == ["knee_angle_r_moment"] and not degrees and np.allclose(data, -5.0)
    write_muscle_table(tmp_path / "a.sto", t, {"vas_lat_r": t, "rect_fem_r": np.r_[np.nan, t[1:]]}, "activation")
    labels, _, data, _ = read_with_opensim(tmp_path / "a.sto")
    assert labels == ["vas_lat_r", "rect_fem_r"] and np.isnan(data[0, 1]) and np.allclose(data[:, 0], t)


def test_opensim_reads_ground_reactions_in_the_external_loads_layout(tmp_path):
    t = np.linspace(0, 1, 5)
    write_ground_reactions(tmp_path / "grf.mot", t, {"right": {"force_vy": 700 + t}, "left": {"force_vy": 50 * t}})
    labels, _, data, _ = read_with_opensim(tmp_path / "grf.mot")
    assert labels == [f"{p}{s}" for p in ("ground_", "1_ground_") for s in GROUND_REACTION_SUFFIXES]
    np.testing.assert_allclose(data[:, labels.index("ground_force_vy")], 700 + t)
    np.testing.assert_allclose(data[:, labels.index("1_ground_force_vy")], 50 * t)


def test_write_mot_is_the_same_writer(tmp_path):
    write_mot(tmp_path / "k.mot", np.array([0.0, 0.1]), {"knee_angle_r": np.array([-30.0, -40.0])})
    labels, _, data, degrees = read_with_opensim(tmp_path / "k.mot")
    assert labels == ["knee_angle_r"] and degrees and np.allclose(data[:, 0], [-30, -40])


def test_knee_id_and_emg_torque_write_sto_opensim_reads(tmp_path):
    t = np.arange(0, 2, 0.001)
    flexion = 60 + 30 * np.cos(2 * t)
    csv = tmp_path / "k.csv"
    pd.DataFrame({"time": t, "knee_flexion_deg": flexion}).to_csv(csv, index=False)
    assert main(["knee", "id", str(csv), "--out", str(tmp_path / "id.csv"), "--orthosis-mass-kg", "0"]) == 0
    assert main(["knee", "id", str(csv), "--out", str(tmp_path / "id.sto"), "--orthosis-mass-kg", "0"]) == 0
    labels, time, data, _ = read_with_opensim(tmp_path / "id.sto")
    assert labels == ["knee_angle_r_moment"]
    np.testing.assert_allclose(data[:, 0], -pd.read_csv(tmp_path / "id.csv").knee_torque_Nm, rtol=1e-8, atol=1e-8)
    assert read_opensim_table(tmp_path / "id.sto")[1]["inDegrees"] == "no"


def test_knee_simulate_writes_opensim_files_beside_the_parquet(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text("protocol: {cycles: 1}\nphases: [II]\n")
    assert main(["knee", "simulate", "--scenario", str(scenario), "--out", str(tmp_path / "r")]) == 0
    frame = pd.read_parquet(tmp_path / "r" / "timeseries.parquet")
    labels, time, data, degrees = read_with_opensim(tmp_path / "r" / "phase_II_coordinates.mot")
    assert labels == ["knee_angle_r", "knee_angle_r_true", "knee_angle_r_reference", "knee_angle_r_fd"] and degrees
    np.testing.assert_allclose(data[:, 0], -frame.theta_measured_deg, atol=1e-8)
    labels, _, data, _ = read_with_opensim(tmp_path / "r" / "phase_II_generalized_forces.sto")
    assert labels[0] == "knee_angle_r_moment" and "knee_angle_r_moment_orthosis" in labels
    np.testing.assert_allclose(data[:, 0], -frame.tau_id_Nm, atol=1e-8)


def test_emg_torque_sto_writes_moments_activations_and_forces_opensim_reads(tmp_path):
    from hexo_drake.models.virtual_subject import flexion_extension_recording
    from hexo_drake.muscles.geometry import EMG_MUSCLES

    trial = tmp_path / "trial.csv"
    flexion_extension_recording(4.0, period_s=4.0, trial=7).to_csv(trial, index=False)
    assert main(["emg", "torque", str(trial), "--out", str(tmp_path / "t.csv")]) == 0
    assert main(["emg", "torque", str(trial), "--out", str(tmp_path / "t.sto")]) == 0
    table = pd.read_csv(tmp_path / "t.csv")
    labels, _, data, _ = read_with_opensim(tmp_path / "t.sto")
    assert labels == ["knee_angle_r_moment"]
    np.testing.assert_allclose(data[:, 0], -table.knee_torque_Nm, rtol=1e-8, atol=1e-8)
    for name, suffix in (("t_activations.sto", "_activation"), ("t_muscle_forces.sto", "_force_N")):
        labels, _, data, _ = read_with_opensim(tmp_path / name)
        assert labels == list(EMG_MUSCLES)
        np.testing.assert_allclose(data, table[[f"{m}{suffix}" for m in EMG_MUSCLES]], rtol=1e-8, atol=1e-8)


@pytest.mark.slow
def test_walking_study_writes_opensim_files_in_the_models_names_and_signs(tmp_path, shared_dir):
    """The walking study's OpenSim files name the coordinates as gait10dof18musc does (OpenSim's own coordinate
    set of the model) and carry its signs: the simulated knee_angle_r tracks the trial's own IK knee_angle_r
    (flexion negative, ~−60° in swing) within a few degrees RMS; the two feet's vertical forces average, over the
    trial, to the force plates' average (both are the body's weight plus its mean vertical acceleration, ~0)."""
    from hexo_drake.studies.walking import WalkingScenario, run_walking_study, write_reproduction

    scenario = WalkingScenario(conditions=["no_device"], replay=False)
    table, metrics, runs = run_walking_study(scenario, progress=lambda message: None)
    write_reproduction(tmp_path, scenario, table, metrics, runs)
    labels, time, data, degrees = read_with_opensim(tmp_path / "no_device_coordinates.mot")
    model = opensim.Model(str(shared_dir / "data" / "gait10dof18musc" / "subject01.osim"))
    coordinates = {model.getCoordinateSet().get(i).getName() for i in range(model.getCoordinateSet().getSize())}
    assert degrees and set(labels) <= coordinates
    ik = read_with_opensim(shared_dir / "data" / "gait10dof18musc" / "subject01_walk_IK.mot")
    inside = (time > ik[1][0] + 0.1) & (time < ik[1][-1] - 0.1)
    recorded = np.interp(time[inside], ik[1], ik[2][:, ik[0].index("knee_angle_r")])
    simulated = data[inside, labels.index("knee_angle_r")]
    assert recorded.min() < -50.0 and np.sqrt(np.mean((simulated - recorded) ** 2)) < 3.0
    labels, _, forces, _ = read_with_opensim(tmp_path / "no_device_generalized_forces.sto")
    assert {f"{c}_moment" for c in coordinates} >= set(labels) and "knee_angle_r_moment" in labels
    labels, _, grf, _ = read_with_opensim(tmp_path / "no_device_ground_reactions.mot")
    total = grf[:, labels.index("ground_force_vy")] + grf[:, labels.index("1_ground_force_vy")]
    measured = (table.grf_r_z_measured_N + table.grf_l_z_measured_N).to_numpy()
    assert total.mean() == pytest.approx(measured.mean(), rel=0.1)
