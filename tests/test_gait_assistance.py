"""The gait-phase-timed assistance (hexo_drake.control.gait_assistance): the profile in closed form, the
actuator-limit check, and in the walking simulation the device's phase estimate from its own foot switches."""

import math

import numpy as np
import pytest

from hexo_drake.cli import main
from hexo_drake.control.gait_assistance import AssistanceBump, GaitAssistanceParameters, profile
from hexo_drake.errors import HexoInputError
from hexo_drake.gait_events import stance_phases
from hexo_drake.io.reference_trial import load_reference_trial
from hexo_drake.studies.walking import WalkingScenario, run_walking_study, simulate_walking


def test_profile_is_a_raised_cosine():
    """Zero outside [start, end], the peak at the middle, the mean over the bump half the peak; bumps add."""
    bump = AssistanceBump("hip", 20.0, 60.0, 12.0)
    phase = np.linspace(0.0, 1.0, 100001)
    torque = profile([bump], "hip", phase)
    assert np.all(torque[(phase < 0.2) | (phase > 0.6)] == 0)
    assert profile([bump], "hip", [0.4])[0] == pytest.approx(12.0, abs=1e-12)
    inside = (phase >= 0.2) & (phase <= 0.6)
    assert torque[inside].mean() == pytest.approx(6.0, rel=1e-3)
    assert np.all(profile([bump], "knee", phase) == 0)
    other = AssistanceBump("hip", 30.0, 50.0, -4.0)
    np.testing.assert_allclose(profile([bump, other], "hip", phase), torque + profile([other], "hip", phase))


def test_profile_beyond_the_actuators_is_refused():
    GaitAssistanceParameters().check_limit(35.0)  # the default is within the Exo-H3-like ±35 N·m
    with pytest.raises(HexoInputError, match="hip profile peaks at 40 N·m.*torque_limit_Nm"):
        GaitAssistanceParameters(bumps=[AssistanceBump("hip", 0.0, 40.0, 40.0)]).check_limit(35.0)
    overlapping = [AssistanceBump("knee", 0.0, 40.0, 20.0), AssistanceBump("knee", 10.0, 30.0, 20.0)]
    with pytest.raises(HexoInputError, match="knee profile peaks at 40"):
        GaitAssistanceParameters(bumps=overlapping).check_limit(35.0)
    with pytest.raises(HexoInputError, match="joint must be one of"):
        AssistanceBump("ankle", 0.0, 10.0, 1.0)
    with pytest.raises(HexoInputError, match="start_pct < end_pct"):
        AssistanceBump("hip", 50.0, 10.0, 1.0)


def test_an_assistance_beyond_the_actuators_is_one_error_before_anything_runs(tmp_path):
    scenario = tmp_path / "walking.yaml"
    scenario.write_text("conditions: [phase_assist]\nassistance:\n  bumps:\n"
                        "    - {joint: hip, start_pct: 0.0, end_pct: 30.0, peak_Nm: -50.0}\n")
    out = tmp_path / "out"
    assert main(["reproduce", "walking", "--scenario", str(scenario), "--out", str(out)]) == 2
    assert not out.exists()
    with pytest.raises(HexoInputError, match="beyond the actuators' limit"):
        run_walking_study(WalkingScenario(conditions=["phase_assist"], assistance=GaitAssistanceParameters(
            bumps=[AssistanceBump("hip", 0.0, 30.0, -50.0)])))


@pytest.mark.slow
def test_the_device_times_its_assistance_from_its_own_foot_switches():
    """The phase restarts at each heel strike of the foot plate (its vertical ground force through 20 N for at
    least the 40 ms debounce; the scuffs of the swing foot are shorter): once confirmed, the phase is the time since
    the closure over the stride (walking: 0.9-1.6 s), within a step of debounce / stride; it runs at one stride per
    last stride time, and the command is the profile at the estimated phase."""
    scenario = WalkingScenario(conditions=["phase_assist"], replay=False)
    run = simulate_walking(scenario, load_reference_trial(), "phase_assist")
    h = run.wb.plant.time_step()
    phase, command = run.assistance[:, :2], run.assistance[:, 2:]
    for i, side in enumerate(("r", "l")):
        debounce = scenario.assistance.debounce_s
        strikes = [p.heel_strike_s for p in stance_phases(run.time_s, run.load_N[side])
                   if 2 * h < p.heel_strike_s and p.toe_off_s - p.heel_strike_s > debounce]  # not the initial stance
        assert strikes
        for t in strikes:
            k = int(np.searchsorted(run.time_s, t + debounce)) + 1  # a step after the confirmation
            assert debounce / 1.6 - h / 0.9 <= phase[k, i] <= debounce / 0.9 + 2 * h / 0.9
        known = np.isfinite(phase[:, i])
        for j, joint in ((0, "hip"), (1, "knee")):
            np.testing.assert_allclose(command[known, 3 * i + j],
                                       profile(scenario.assistance.bumps, joint, phase[known, i]), atol=1e-12)
        rising = np.diff(phase[:, i])
        steady = known[1:] & known[:-1] & (rising > 0) & (phase[1:, i] < 1.0)
        assert np.all(rising[steady] * 1.0 / h > 0.5) and np.all(rising[steady] / h < 2.0)  # 1/stride, ≈ 1/1.2 s
    assert not math.isnan(float(np.nanmax(np.abs(command))))
