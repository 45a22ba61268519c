"""The Gymnasium balance environment (hexo_drake.gym_env): one step's cost against the same simulated time of the
closed-loop Diagram, measured side by side in this process.

- Baseline: the study's assisted closed loop (postural control, sensors, UKF, LQR; 100 % strength, quiet stance:
  a zero action does not recover the default translation) advanced by one Simulator, per 5 ms (one env step's
  simulated time).
- One env step with a zero action (the agent's own cost left out): target <= 1.2x the baseline.
- One env step with the project's assistance as the policy (its UKF and LQR in their own Simulator): the same
  work as the baseline through the Gymnasium interface.
"""

import time

import numpy as np
from pydrake.systems.analysis import Simulator

from hexo_drake.gym_env import AssistancePolicy, BalanceEnv
from hexo_drake.studies.balance import BalanceScenario, build_balance_diagram, initial_context

CHUNK_S = 0.5
CHUNKS = 8
"""The three runs advance in turns by 0.5 s, 8 times; each turn's ratios are paired in time (the machine's load
changes between turns, hardly within one), the median pair reported."""


def _closed_loop(scenario: BalanceScenario):
    trial = build_balance_diagram(scenario, 1.0, True, None)
    simulator = Simulator(trial.diagram, initial_context(trial))
    simulator.Initialize()

    def chunk() -> float:
        start = time.perf_counter()
        simulator.AdvanceTo(simulator.get_context().get_time() + CHUNK_S)
        return time.perf_counter() - start
    return chunk


def _env(env: BalanceEnv, policy=None):
    state = {"observation": env.reset(seed=0)[0]}
    zero = np.zeros(env.action_space.shape)

    def chunk() -> float:
        start = time.perf_counter()
        for _ in range(int(round(CHUNK_S / env.time_step))):
            observation = state["observation"]
            state["observation"], _, terminated, truncated, _ = env.step(zero if policy is None else policy(observation))
            if terminated or truncated:
                raise RuntimeError("the benchmark trial ended early")
        return time.perf_counter() - start
    return chunk


def run() -> list[dict]:
    scenario = BalanceScenario(duration_s=CHUNK_S * CHUNKS + 1.0)
    bare_env, assisted_env = BalanceEnv(scenario, 1.0, None), BalanceEnv(scenario, 1.0, None)
    runs = [_closed_loop(scenario), _env(bare_env), _env(assisted_env, AssistancePolicy(assisted_env))]
    times = np.array([[run() for run in runs] for _ in range(CHUNKS)])  # chunk × (loop, bare, assisted)
    steps = CHUNK_S / bare_env.time_step
    loop_step, bare_step, assisted_step = np.median(times, axis=0) / steps
    bare_ratio, assisted_ratio = np.median(times[:, 1] / times[:, 0]), np.median(times[:, 2] / times[:, 0])
    print(f"gym: env step {1e6 * bare_step:.0f} µs (zero action), {1e6 * assisted_step:.0f} µs (assistance policy); "
          f"closed loop {1e6 * loop_step:.0f} µs per {1e3 * bare_env.time_step:g} ms; paired ratios "
          f"{np.round(times[:, 1] / times[:, 0], 2)}")
    return [
        {"benchmark": "gym env step, zero action (vs closed loop per step)", "value": 1e6 * bare_step, "unit": "µs",
         "baseline": 1e6 * loop_step, "ratio": bare_ratio, "target": "<= 1.2x"},
        {"benchmark": "gym env step + assistance policy (vs closed loop)", "value": 1e6 * assisted_step, "unit": "µs",
         "baseline": 1e6 * loop_step, "ratio": assisted_ratio, "target": ""},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
