"""The Gymnasium balance environment (hexo_drake.gym_env) and the device-controller slot of the balance Diagram."""

import math
import warnings

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import BasicVector, LeafSystem  # noqa: E402

from hexo_drake.errors import HexoInputError  # noqa: E402
from hexo_drake.gym_env import AssistancePolicy, BalanceEnv, run_episode  # noqa: E402
from hexo_drake.models.sensors import MEASUREMENT_SIZE  # noqa: E402
from hexo_drake.models.whole_body import EXO_JOINTS  # noqa: E402
from hexo_drake.studies.balance import (BalanceScenario, build_balance_diagram, initial_context,  # noqa: E402
                                        simulate_trial)

SCENARIO = BalanceScenario(duration_s=1.6)


def test_check_env_passes():
    env = BalanceEnv(BalanceScenario(duration_s=1.1), 0.4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's advice (normalised boxes, finite bounds), not failures
        check_env(env)
    assert env.observation_space.shape == (MEASUREMENT_SIZE,)
    assert np.all(env.action_space.high == env.torque_limit_Nm) and np.all(env.action_space.low == -env.torque_limit_Nm)


@pytest.mark.parametrize("size_m", [0.12, 0.3])  # the figure trial (recovered) and one beyond the limit (falls)
def test_assistance_as_a_policy_reproduces_the_closed_loop(size_m):
    """The project's controller through observation → action gives the closed loop's trial. Tolerance: the policy
    runs the controller's events at the closed loop's instants on the same states (module doc), so the COM agrees
    to round-off; one 5 ms step of lag in a single command (the first one) already moves the COM by ≈ 5e-6 m
    (seen while building this), so 1e-9 m tells a lockstep from a slip. The study's first sample is recorded
    after the t = 0 update (Drake handles the initial time's events in the first AdvanceTo), so from t = 10 ms."""
    perturbation = SCENARIO.perturbation("translation_backward", size_m)
    env = BalanceEnv(SCENARIO, 0.4, perturbation)
    episode = run_episode(env, AssistancePolicy(env), seed=3)
    trial = simulate_trial(SCENARIO, 0.4, True, perturbation, seed=3)
    outcome, frame = trial.outcome, trial.frame
    assert episode["recovered"] == outcome["recovered"]
    assert episode["fall_reason"] == outcome["fall_reason"]
    assert outcome["recovered"] == (size_m < 0.2)  # both cases are exercised
    if not outcome["recovered"]:  # the env checks every 5 ms step, the study every 10 ms
        assert outcome["fall_time_s"] - 0.01 < episode["time_s"][-1] <= outcome["fall_time_s"] + 1e-9
    samples = np.rint(frame.time_s.to_numpy() / env.time_step).astype(int)[1:]
    samples = samples[samples < len(episode["com_x_m"])]
    assert len(samples) > 50
    np.testing.assert_allclose(episode["com_x_m"][samples], frame.com_x_m.to_numpy()[1:len(samples) + 1], rtol=0,
                               atol=1e-9)
    assert np.all(episode["reward"] <= env.time_step + 1e-12)


def test_actions_beyond_the_actuator_limits_are_clipped_and_non_finite_refused():
    env = BalanceEnv(SCENARIO, 1.0, None)
    limit = env.torque_limit_Nm
    observations = []
    for action in (np.full(6, 10 * limit), np.full(6, limit)):
        env.reset(seed=1)
        observation, _, _, _, info = env.step(action)
        for _ in range(3):
            observation, _, _, _, _ = env.step(action)
        observations.append(observation)
        assert info["action_clipped"] == bool(np.any(action > limit))
    np.testing.assert_array_equal(observations[0], observations[1])  # 10x the limit acts as the limit
    env.reset(seed=1)
    with pytest.raises(HexoInputError, match="finite joint torques"):
        env.step(np.r_[np.zeros(5), math.nan])
    with pytest.raises(HexoInputError, match="6 finite joint torques"):
        env.step(np.zeros(4))


class _ConstantAnkleCommand(LeafSystem):
    """A user's device controller: +``torque`` on both ankles; keeps the last measurement it was given."""

    def __init__(self, torque: float):
        super().__init__()
        self.torque = torque
        self.measurement = self.DeclareVectorInputPort("measurement", MEASUREMENT_SIZE)
        self.DeclareVectorOutputPort("exo_command", len(EXO_JOINTS), self._command)

    def _command(self, context, output: BasicVector):
        self.seen = self.measurement.Eval(context).copy()
        command = np.zeros(len(EXO_JOINTS))
        command[[EXO_JOINTS.index("exo_ankle_r"), EXO_JOINTS.index("exo_ankle_l")]] = self.torque
        output.SetFromVector(command)


def test_a_user_leaf_system_drives_the_device_from_its_sensors():
    user = _ConstantAnkleCommand(10.0)
    trial = build_balance_diagram(SCENARIO, 1.0, True, None, controller=user)
    simulator = Simulator(trial.diagram, initial_context(trial))
    simulator.AdvanceTo(0.1)
    context = simulator.get_context()
    wb, wb_context = trial.wb, trial.wb.diagram.GetMyContextFromRoot(context)
    torque = wb.diagram.GetOutputPort("exo_torque").Eval(wb_context)
    velocity = wb.diagram.GetOutputPort("exo_state").Eval(wb_context)[9 + 3:]
    p = wb.config.actuators
    expected = np.where(np.isin(np.arange(6), [EXO_JOINTS.index("exo_ankle_r"), EXO_JOINTS.index("exo_ankle_l")]),
                        10.0, 0.0) - p.coulomb_friction_Nm * np.tanh(velocity / p.friction_smoothing_rad_per_s)
    np.testing.assert_allclose(torque, expected, atol=1e-12)  # exo_actuators' law on the user's command
    np.testing.assert_array_equal(user.seen, trial.diagram.GetOutputPort("measurement").Eval(context))


def test_a_device_controller_without_the_command_port_or_without_assistance_is_refused():
    class NoCommand(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("torque", 6, lambda context, output: output.SetFromVector(np.zeros(6)))

    with pytest.raises(HexoInputError, match="exo_command"):
        build_balance_diagram(SCENARIO, 1.0, True, None, controller=NoCommand())
    with pytest.raises(HexoInputError, match="assisted=True"):
        build_balance_diagram(SCENARIO, 1.0, False, None, controller=_ConstantAnkleCommand(0.0))


def test_a_user_controller_commanding_nothing_runs_the_study_trial_of_the_passive_device():
    """Zero commands from a user's controller in the slot is the unassisted trial: same physics (the sensors
    only read), so the same COM sample for sample."""
    perturbation = SCENARIO.translation
    user = simulate_trial(SCENARIO, 0.4, True, perturbation, controller=_ConstantAnkleCommand(0.0))
    passive = simulate_trial(SCENARIO, 0.4, False, perturbation)
    assert user.outcome["recovered"] == passive.outcome["recovered"]
    np.testing.assert_allclose(user.frame.com_x_m, passive.frame.com_x_m, rtol=0, atol=1e-12)
