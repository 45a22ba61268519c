"""A Gymnasium environment of the feet-in-place balance task (:mod:`hexo_drake.studies.balance`) on
``pydrake.gym.DrakeGymEnv``, for exoskeleton controller research (``pip install 'hexo-drake[gym]'``).

The Diagram is the study's own (:func:`~hexo_drake.studies.balance.build_balance_diagram`): the whole body at
the user's strength on its delayed postural control, the perturbation, the device's sensors, and in the
device-controller slot the agent's action:

- observation: the device's own sensors (:mod:`hexo_drake.models.sensors`, 9 values: the six encoder angles
  (rad, order :data:`~hexo_drake.models.whole_body.EXO_JOINTS`), the IMU's pitch rate (rad/s) and
  accelerometer x, z (m/s², pelvis frame)), noise and biases included, as the sensors hold it at the end of
  the step, the next control tick (a new sample every ``sensors.sample_period_s``, 10 ms, taken
  ``sample_lead_s`` before a tick); nothing of the human.
- action: the six joint motor torque commands (N·m, order :data:`~hexo_drake.mtg.JOINTS`), held over the step.
  The action space is ±``torque_limit_Nm`` (35 N·m, :mod:`hexo_drake.models.exo_actuators`); an action outside
  it is clipped to it (``info["action_clipped"]``), a non-finite one refused (:class:`HexoInputError`).
  The actuators then apply their speed-dependent limit and friction, as for any command.
- step: ``time_step_s``, by default the plant's 5 ms step, which is also the project's assistance update
  period, so that :class:`AssistancePolicy` reproduces the closed loop (below).
- reward per step: ``h·(1 − (e/m₀)² − 0.1·mean((u/τ_max)²))``, h the step (s), e the COM's displacement
  relative to the feet since t = 0 (m), m₀ the COM's margin to the nearer edge of the support polygon at
  t = 0 (m), u the applied command: at most h per step while the COM stays where it stood, zero with the COM
  at an edge, the effort weighted 10× below staying upright (ASSUMED). A fall's penalty is the reward lost.
- termination: a fall as the study defines it (:func:`~hexo_drake.studies.balance.fall_reason`: the COM
  outside the support polygon, a foot lifting, the pelvis dropping; ``info["fall_reason"]``), checked after
  every step (the study checks every 10 ms). Truncation: at ``scenario.duration_s``.
- reset: the trial's settled quiet stance at t = 0 (:func:`~hexo_drake.studies.balance.initial_context`:
  ``settle_s`` before t = 0 under the project's device controller, the device as switched on), sensor noise
  seeded by ``reset(seed=...)`` (else the scenario's seed on the first reset, then draws of the env's RNG).

:class:`AssistancePolicy` runs the project's device controller (UKF → LQR,
:func:`~hexo_drake.studies.balance.device_controller`) as a policy in its own Simulator, advanced in lockstep
with the environment: the filter fuses each sample before the control tick at the sample period's end
(sensors module doc), i.e. the sample the observation at that tick shows, and the command it emits changes
only at its 5 ms updates; so with 5 ms steps the policy's commands are the closed loop's, step for step.
A user's own LeafSystem goes into the same slot of the study's Diagram through
``build_balance_diagram(..., controller=...)`` (or ``simulate_trial(..., controller=...)``).

Importing this module registers the environment as ``gymnasium.make("hexo_drake/Balance-v0", **kwargs)``
(keyword arguments as :class:`BalanceEnv`'s).
"""

import gymnasium as gym
import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.gym import DrakeGymEnv
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import PassThrough

from hexo_drake.errors import HexoInputError
from hexo_drake.models.sensors import MEASUREMENT_SIZE
from hexo_drake.models.whole_body import EXO_JOINTS
from hexo_drake.perturbations import Perturbation
from hexo_drake.studies.balance import (BalanceScenario, build_balance_diagram, device_controller, fall_reason,
                                        initial_context, sole_points)

EFFORT_WEIGHT = 0.1
"""ASSUMED: a full-torque command on every joint costs a tenth of standing still (module doc)."""
DEVICE = "device_controller"
"""The name of the device-controller slot's system in the study's Diagram."""


def _action_slot():
    """The device-controller slot given to the agent: input ``action`` passed to output ``exo_command``."""
    builder = DiagramBuilder()
    through = builder.AddNamedSystem("action", PassThrough(len(EXO_JOINTS)))
    builder.ExportInput(through.get_input_port(), "action")
    builder.ExportOutput(through.get_output_port(), "exo_command")
    diagram = builder.Build()
    diagram.set_name(DEVICE)
    return diagram


def _copy_states(source: Diagram, source_context, target: Diagram, target_context) -> None:
    """Every leaf system's state and parameters from ``source`` into the same-named one of ``target`` (two
    builds of one Diagram; the contexts are their roots'), but the device-controller slot's and SceneGraph's
    (its geometry ids are per build)."""
    for system in source.GetSystems():
        name = system.get_name()
        if name == DEVICE or isinstance(system, SceneGraph):
            continue
        other = target.GetSubsystemByName(name)
        if isinstance(system, Diagram):
            _copy_states(system, source_context, other, target_context)
        else:
            other.GetMyMutableContextFromRoot(target_context).SetStateAndParametersFrom(
                system.GetMyContextFromRoot(source_context))


class BalanceEnv(DrakeGymEnv):
    """The balance task as a Gymnasium environment (module doc) for the user at ``strength_factor``.
    ``perturbation``: "translation" (default) the scenario's base translation (the study's Fig. 1 C-D trial),
    any :class:`~hexo_drake.perturbations.Perturbation` (e.g. ``scenario.perturbation(kind, size)``), or None
    (quiet stance)."""

    def __init__(self, scenario: BalanceScenario = BalanceScenario(), strength_factor: float = 1.0,
                 perturbation: Perturbation | None | str = "translation", time_step_s: float | None = None):
        if isinstance(perturbation, str):
            if perturbation != "translation":
                raise HexoInputError(f"balance env: perturbation must be 'translation', a Perturbation or None, "
                                     f"got {perturbation!r}")
            perturbation = scenario.translation
        self.scenario, self.strength_factor, self.perturbation = scenario, strength_factor, perturbation
        self.trial = build_balance_diagram(scenario, strength_factor, True, perturbation, controller=_action_slot())
        # the project's closed loop, for the settled state at t = 0 (module doc)
        self.reference = build_balance_diagram(scenario, strength_factor, True, perturbation)
        wb = self.trial.wb
        plant_step = wb.config.time_step_s
        h = plant_step if time_step_s is None else float(time_step_s)
        if not (h > 0 and abs(h / plant_step - round(h / plant_step)) < 1e-9):
            raise HexoInputError(f"balance env: time_step_s must be a positive multiple of the plant's step "
                                 f"({plant_step:g} s), got {time_step_s}")
        self.torque_limit_Nm = wb.config.actuators.torque_limit_Nm
        limit = np.full(len(EXO_JOINTS), self.torque_limit_Nm)
        super().__init__(Simulator(self.trial.diagram), h, gym.spaces.Box(-limit, limit, dtype=np.float64),
                         gym.spaces.Box(-np.inf, np.inf, (MEASUREMENT_SIZE,), dtype=np.float64), self._reward,
                         action_port_id="action", observation_port_id="measurement", reset_handler=self._reset)
        self.metadata["render_fps"] = 1.0 / h
        self.steps = 0
        self.episodes = 0
        self.settled_context = None
        """The reference closed loop's context after the settling of the last reset."""
        soles = sole_points(wb)  # (body, heel or toe point) → body, its points as columns
        self._soles = [(body.body_frame(), np.column_stack([p for b, p in soles if b is body]))
                       for body in dict.fromkeys(b for b, _ in soles)]
        self._instances = [wb.human, wb.exo]
        self._pelvis_z = wb.plant.GetJointByName("pelvis_z", wb.human).position_start()
        self._first_reset = True

    def _measure(self, context) -> dict:
        """COM, support polygon (the soles' rearmost heel and foremost toe, as the study's ``support_polygon``),
        foot lift and pelvis height of ``context`` (the study's fall quantities)."""
        plant, plant_context = self.trial.wb.plant, self.trial.wb.plant.GetMyContextFromRoot(context)
        soles = np.hstack([plant.CalcPointsPositions(plant_context, frame, points, plant.world_frame())
                           for frame, points in self._soles])
        return {"com_x_m": plant.CalcCenterOfMassPositionInWorld(plant_context, self._instances)[0],
                "heel_x_m": soles[0].min(), "toe_x_m": soles[0].max(), "foot_lift_m": soles[2].max(),
                "pelvis_z_m": plant.GetPositions(plant_context)[self._pelvis_z]}

    def _reset(self, simulator, context, seed) -> None:
        if seed is None:
            seed = self.scenario.seed if self._first_reset else int(self.np_random.integers(2**31))
        self._first_reset = False
        settled = initial_context(self.reference, seed)
        _copy_states(self.reference.diagram, settled, self.trial.diagram, context)
        self.settled_context = settled
        self._action = self.action_port.FixValue(context, np.zeros(len(EXO_JOINTS)))
        simulator.Initialize()
        self.steps = 0
        self.episodes += 1
        self._start = self._measure(context)
        self._last = self._start
        self._applied = np.zeros(len(EXO_JOINTS))

    def _reward(self, system, context) -> float:
        self._last = now = self._measure(context)
        start = self._start
        displacement = (now["com_x_m"] - now["heel_x_m"]) - (start["com_x_m"] - start["heel_x_m"])
        margin = min(start["com_x_m"] - start["heel_x_m"], start["toe_x_m"] - start["com_x_m"])
        effort = float(np.mean((self._applied / self.torque_limit_Nm) ** 2))
        return self.time_step * (1.0 - (displacement / margin) ** 2 - EFFORT_WEIGHT * effort)

    def step(self, action):
        """Apply ``action`` (clipped to the action space, module doc) for one step; the study's fall ends the
        episode (``terminated``), the trial's duration truncates it."""
        assert self.simulator, "You must call reset() first"
        action = np.asarray(action, dtype=float).reshape(-1)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise HexoInputError(f"balance env: the action must be {self.action_space.shape[0]} finite joint torques "
                                 f"(N·m, order {list(EXO_JOINTS)}), got {action!r}")
        self._applied = np.clip(action, self.action_space.low, self.action_space.high)
        context = self.simulator.get_mutable_context()
        self._action.GetMutableData().get_mutable_value().SetFromVector(self._applied)  # fixed once per episode
        self.steps += 1
        self.simulator.AdvanceTo(self.steps * self.time_step)  # k·h, as Drake times its periodic events
        observation = self.observation_port.Eval(context)
        reward = self.reward(self.simulator.get_system(), context)
        now = self._last
        reason = fall_reason(self.scenario.fall, now["com_x_m"], now["heel_x_m"], now["toe_x_m"], now["foot_lift_m"],
                             self._start["pelvis_z_m"] - now["pelvis_z_m"])
        truncated = reason is None and self.steps * self.time_step >= self.scenario.duration_s - 1e-9
        info = {"time_s": context.get_time(), "fall_reason": reason or "", "com_x_m": now["com_x_m"],
                "action_clipped": bool(np.any(self._applied != action))}
        return observation, reward, reason is not None, truncated, info


class AssistancePolicy:
    """The project's device controller (UKF → LQR assistance) as a policy of ``env``: ``policy(observation)``
    → action, its own Simulator advanced to the env's time with the measurement held at the observation and
    started from the env's settled controller state at each new episode (module doc)."""

    def __init__(self, env: BalanceEnv):
        reference = env.reference
        self.env = env
        self.controller = device_controller(env.scenario, reference.wb, reference.chain, reference.q_ref)
        self._measurement = self.controller.GetInputPort("measurement")
        self._command = self.controller.GetOutputPort("exo_command")
        self._episode = None
        self._simulator = None

    def __call__(self, observation) -> np.ndarray:
        env = self.env
        if self._episode != env.episodes:  # a new episode: start from the settled controller
            context = self.controller.CreateDefaultContext()
            context.SetStateAndParametersFrom(env.reference.diagram.GetSubsystemByName(DEVICE).GetMyContextFromRoot(
                env.settled_context))
            self._simulator = Simulator(self.controller, context)
            self._simulator.Initialize()
            self._episode = env.episodes
        context = self._simulator.get_mutable_context()
        self._measurement.FixValue(context, np.asarray(observation, float))
        now = env.simulator.get_context().get_time()
        if now > context.get_time():  # the events before now; those at now are the env's next step's, as in Drake
            self._simulator.AdvanceTo(now)
        return self._command.Eval(context).copy()


def run_episode(env: BalanceEnv, policy, seed: int | None = None) -> dict:
    """One episode of ``policy`` (observation → action): per step time, COM and reward; the fall's reason."""
    observation, _ = env.reset(seed=seed)
    times, com, rewards, reason = [0.0], [env._start["com_x_m"]], [], ""
    while True:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        times.append(info["time_s"])
        com.append(info["com_x_m"])
        rewards.append(reward)
        if terminated or truncated:
            reason = info["fall_reason"]
            break
    return {"time_s": np.array(times), "com_x_m": np.array(com), "reward": np.array(rewards),
            "fall_reason": reason, "recovered": not reason, "return": float(np.sum(rewards))}


gym.register(id="hexo_drake/Balance-v0", entry_point=BalanceEnv)
