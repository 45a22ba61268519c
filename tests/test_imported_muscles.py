"""An imported OpenSim model's own knee muscles (hexo_drake.muscles.opensim_fit at import, geometry.knee_muscles
with ``model=``): parameters and moment arms against OpenSim's own, without and with a hip coordinate."""

import math

import numpy as np
import pytest

from hexo_drake.errors import HexoInputError
from hexo_drake.models.subject import load_subject
from hexo_drake.muscles.geometry import EMG_MUSCLES, knee_muscle_data, knee_muscles, muscle_table

SUBJECT = load_subject("gait2392")
# off the import's 2° grid (and its 4° moment-arm grid): odd degrees
KNEE_DEG = np.arange(1.0, 120.0, 6.0)


def _opensim_sample(opensim, path, names, knee_deg, hip_deg=None):
    """OpenSim's l_mt and moment arm (positive = extension) at the knee angles, other coordinates 0."""
    opensim.Logger.setLevelString("error")
    model = opensim.Model(str(path))
    state = model.initSystem()
    for coordinate in model.getCoordinateSet():
        coordinate.setValue(state, 0.0, False)
    if hip_deg is not None:
        model.getCoordinateSet().get("hip_flexion_r").setValue(state, math.radians(hip_deg), False)
    knee = model.getCoordinateSet().get("knee_angle_r")
    length, arm = np.empty((len(names), len(knee_deg))), np.empty((len(names), len(knee_deg)))
    for i, theta in enumerate(knee_deg):
        knee.setValue(state, -math.radians(theta), False)
        model.realizePosition(state)
        for k, name in enumerate(names):
            muscle = model.getMuscles().get(name)
            length[k, i], arm[k, i] = muscle.getLength(state), muscle.computeMomentArm(state, knee)
    return model, length, arm


def _rms(a, b):
    return np.sqrt(np.mean((a - b) ** 2, axis=-1))


@pytest.fixture(scope="module")
def opensim():
    return pytest.importorskip("opensim")


def test_seated_model_muscles_match_opensims_moment_arms(opensim, shared_dir):
    """The shipped import of gait2392_knee_seated_5musc.osim (no hip coordinate: seated at the model's 90°): the
    five EMG muscles found by crossing the knee, and their fitted length and moment arm against OpenSim's
    ``computeMomentArm`` off the fit's grid: RMS within the project's 1 mm moment-arm target and 0.1 mm length
    (tests/test_muscle_geometry.py), as the shipped gait2392 fit is."""
    muscles = knee_muscles(SUBJECT, None, model="gait2392_knee_seated")
    assert set(muscles.names) == set(EMG_MUSCLES)
    _, length, arm = _opensim_sample(opensim, shared_dir / "models/opensim/gait2392_knee_seated_5musc.osim",
                                     muscles.names, KNEE_DEG)
    theta = np.radians(KNEE_DEG)
    assert np.all(_rms(muscles.l_mt(theta), length) < 1e-4)
    assert np.all(_rms(-muscles.r_flex(theta), arm) < 1e-3)
    # and it is the shipped gait2392 fit's geometry and parameters (the same model, fitted on another grid)
    generic = knee_muscles(SUBJECT, muscles.names)
    assert np.all(_rms(muscles.r_flex(theta), generic.r_flex(theta)) < 1e-3)
    assert muscles.max_isometric_force_N == generic.max_isometric_force_N
    assert muscles.tendon_slack_length_m == pytest.approx(generic.tendon_slack_length_m, rel=1e-12)
    assert muscles.curves == generic.curves


def test_scaled_model_gives_its_own_muscle_parameters(opensim, shared_dir):
    """subject01 (gait10dof18musc scaled by OpenSim's Scale tool; Millard 2012 muscles): its knee muscles, F0, l_opt,
    l_ts, pennation and v_max as OpenSim reads them from the file, unscaled by hexo, and the two-joint muscles'
    moment arms following the hip (hip 0° and 45°) within 1 mm RMS of OpenSim's."""
    path = shared_dir / "data/gait10dof18musc/subject01.osim"
    names = tuple(knee_muscle_data("subject01")["muscles"])
    assert set(names) == {"hamstrings_r", "bifemsh_r", "rect_fem_r", "vasti_r", "gastroc_r"}
    for hip_deg in (0.0, 45.0):
        muscles = knee_muscles(SUBJECT, names, hip_deg=hip_deg, model="subject01")
        model, length, arm = _opensim_sample(opensim, path, names, KNEE_DEG, hip_deg)
        theta = np.radians(KNEE_DEG)
        assert np.all(_rms(-muscles.r_flex(theta), arm) < 1e-3), hip_deg
        assert np.all(_rms(muscles.l_mt(theta), length) < 2e-4), hip_deg
    for k, name in enumerate(names):
        theirs = model.getMuscles().get(name)
        assert muscles.max_isometric_force_N[k] == theirs.getMaxIsometricForce()
        assert muscles.optimal_fiber_length_m[k] == theirs.getOptimalFiberLength()
        assert muscles.tendon_slack_length_m[k] == theirs.getTendonSlackLength()
        assert muscles.pennation_at_optimal_rad[k] == theirs.getPennationAngleAtOptimalFiberLength()
        assert muscles.max_contraction_velocity_lopt_per_s[k] == theirs.getMaxContractionVelocity()
    assert dict(zip(names, muscles.is_flexor)) == {"hamstrings_r": True, "bifemsh_r": True, "rect_fem_r": False,
                                                  "vasti_r": False, "gastroc_r": True}
    assert "Millard2012EquilibriumMuscle" in knee_muscle_data("subject01")["muscles"]["vasti_r"]["thelen2003"]["curve_source"]


def test_knee_muscles_table_of_a_model_lists_its_muscles():
    table = muscle_table(SUBJECT, [0.0, 60.0], model="subject01")
    assert set(table.muscle) == {"hamstrings_r", "bifemsh_r", "rect_fem_r", "vasti_r", "gastroc_r"}
    at60 = table[np.isclose(table.knee_flexion_deg, 60.0)].set_index("muscle").moment_arm_m
    assert at60["vasti_r"] > 0.02 and at60["hamstrings_r"] < -0.01  # OpenSim's sign, tens of mm


def test_a_muscle_the_model_lacks_is_one_error_naming_them():
    with pytest.raises(HexoInputError, match=r"muscle 'semiten_r' is not a fitted model subject01 knee muscle; "
                                             r"expected one of \['hamstrings_r'"):
        knee_muscles(SUBJECT, ("semiten_r",), model="subject01")
