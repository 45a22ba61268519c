"""Sit-to-stand (hexo_drake.studies.sit_to_stand): ``hexo reproduce sit-to-stand``'s work on the built-in defaults
(plan, inverse dynamics, three simulated rises, figure, parquet, replays), wall and CPU time, beside its stages
measured in the same process: the plan (:func:`prepare`) and one condition's simulation (the baseline: what every
condition costs). The machine is printed with them (``bench_reproduce.py``'s helpers).

Target (issue 12): under 5 min on 2 cores; the ratio is the target over the measured wall time (> 1 meets it).
Nothing is asserted.
"""

import importlib.util
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
TARGET_S = 300.0


def _reproduce_helpers():
    spec = importlib.util.spec_from_file_location("bench_reproduce", HERE / "bench_reproduce.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run() -> list[dict]:
    from hexo_drake.studies.sit_to_stand import (SitToStandScenario, prepare, run_sit_to_stand_study, simulate,
                                                 write_reproduction)

    helpers = _reproduce_helpers()
    print(f"machine: {helpers._machine()}")
    scenario = SitToStandScenario()
    (wb, plan, tau, commands), prepare_wall, _ = helpers._timed(lambda: prepare(scenario))
    _, one_wall, one_cpu = helpers._timed(lambda: simulate(scenario, wb, plan, tau, commands["unassisted"],
                                                           "unassisted"))

    def reproduce():
        table, metrics, runs = run_sit_to_stand_study(scenario)
        with tempfile.TemporaryDirectory() as out:
            write_reproduction(out, scenario, table, metrics, runs)

    _, wall, cpu = helpers._timed(reproduce)
    return [{"benchmark": "reproduce sit-to-stand wall time", "value": wall, "unit": "s", "baseline": one_wall,
             "ratio": TARGET_S / wall, "target": "< 300 s on 2 cores"},
            {"benchmark": "reproduce sit-to-stand CPU time", "value": cpu, "unit": "s"},
            {"benchmark": "  stage plan + inverse dynamics", "value": prepare_wall, "unit": "s"},
            {"benchmark": "  stage one simulated rise (3 s)", "value": one_wall, "unit": "s"},
            {"benchmark": "  stage one simulated rise, CPU", "value": one_cpu, "unit": "s"}]
