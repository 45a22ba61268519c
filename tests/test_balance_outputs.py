"""What the balance study records and shows: trials that start settled, the joint moments and ground reactions of
its time series (units in every new column's name), its OpenSim ground-reaction files and its Fig. 1 C-D."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from pydrake.systems.analysis import Simulator

from hexo_drake.io.kinematics import read_opensim_table
from hexo_drake.io.opensim import GROUND_REACTION_SUFFIXES
from hexo_drake.io.results import figure_formats
from hexo_drake.models.seated_knee import STANDARD_GRAVITY
from hexo_drake.mtg import JOINTS
from hexo_drake.plots import BALANCE_STYLE, balance_com_cop_figure
from hexo_drake.studies.balance import (BalanceScenario, build_balance_diagram, figure_trials, initial_context,
                                        write_reproduction)

SHORT = BalanceScenario(duration_s=1.6)
ONE_FIGURE = dataclasses.replace(SHORT, figure_strengths=[0.4])
COP_SETTLED_TOLERANCE_M = 0.005
"""Quiet-stance COP sway under the sensors' noise is ≈ ±2 mm; 5 mm (2 % of the 22.5 cm foot) is settled. An
unsettled start has no COP at t = 0 (no load on the undeformed contact), then swings by centimetres while the
contact compresses under the body's weight."""


@pytest.fixture(scope="module")
def pair():
    """The 40 % strength Fig. 1 C-D pair (with and without assistance) on 1.6 s trials."""
    return figure_trials(SHORT, 0.4)


def _quiet(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[(frame.time_s >= 0.1) & (frame.time_s < frame.perturbation_onset_s.iloc[0])]


def test_trials_start_settled(pair):
    table, _ = pair
    for name, trial in table.groupby("trial"):
        settled = _quiet(trial).cop_x_m.mean()
        assert abs(trial.cop_x_m.iloc[0] - settled) < COP_SETTLED_TOLERANCE_M, name
        assert abs(trial.pelvis_z_m.iloc[0] - _quiet(trial).pelvis_z_m.mean()) < 5e-4, name  # no sinking (≈ 4 mm)


def test_without_the_settling_the_start_is_off():
    """The same Diagram started at rest without its quiet stance before t = 0: the COP swings far beyond the
    tolerance (what the settling removes), so the test above can tell."""
    trial = build_balance_diagram(SHORT, 0.4, True, SHORT.translation)
    assert trial.settle_s == pytest.approx(0.5)
    cops = []
    for settle in (0.0, trial.settle_s):
        each = dataclasses.replace(trial, settle_s=settle)
        simulator = Simulator(each.diagram, initial_context(each))
        reaction = each.wb.diagram.GetOutputPort("ground_reaction")
        samples = []
        for t in np.arange(0.0, 0.45, 0.01):  # as the study samples
            simulator.AdvanceTo(t)
            samples.append(reaction.Eval(each.wb.diagram.GetMyContextFromRoot(simulator.get_context()))[2])
        cops.append(np.array(samples))
    unsettled, settled = cops
    assert not np.isfinite(unsettled[0])  # at rest on the undeformed contact: no load, no COP
    assert np.abs(unsettled[1:10] - settled[-10:].mean()).max() > 2 * COP_SETTLED_TOLERANCE_M
    assert np.abs(settled - settled[-10:].mean()).max() < COP_SETTLED_TOLERANCE_M


def test_time_series_has_joint_moments_and_ground_reactions_with_units(pair):
    table, _ = pair
    assert "size" not in table.columns and (table.size_m == SHORT.translation.size).all()
    assert {f"mtg_{joint}_Nm" for joint in JOINTS} <= set(table.columns)
    feet = ("r", "l")
    np.testing.assert_allclose(sum(table[f"grf_{s}_fx_N"] for s in feet), table.grf_fx_N, atol=1e-9)
    np.testing.assert_allclose(sum(table[f"grf_{s}_fz_N"] for s in feet), table.grf_fz_N, atol=1e-9)
    moment = sum(table[f"cop_{s}_x_m"] * table[f"grf_{s}_fz_N"] for s in feet)
    np.testing.assert_allclose(moment / table.grf_fz_N, table.cop_x_m, atol=1e-9)  # GroundReaction's own sum
    trial = build_balance_diagram(SHORT, 0.4, True, None)
    weight = STANDARD_GRAVITY * trial.wb.plant.CalcTotalMass(trial.wb.plant.CreateDefaultContext(),
                                                               [trial.wb.human, trial.wb.exo])
    quiet = _quiet(table)
    # standing still the platform carries the body's weight (COM acceleration ≪ 1 % of g in quiet stance)
    np.testing.assert_allclose(quiet.grf_fz_N, weight, rtol=0.01)
    assert table[[f"mtg_{joint}_Nm" for joint in JOINTS]].abs().max().max() > 1.0  # the MTGs' torques, not zeros


def test_study_files(pair, tmp_path):
    table, outcomes = pair
    with figure_formats(["png", "pdf", "svg"]):
        write_reproduction(tmp_path / "out", ONE_FIGURE, table, {"recorded_trials": outcomes})
    out = tmp_path / "out"
    assert all((out / f"fig1_com_cop.{kind}").stat().st_size > 5000 for kind in ("png", "pdf", "svg"))
    written = pd.read_parquet(out / "timeseries.parquet")
    assert {"size_m", "perturbation_onset_s", "grf_r_fz_N", "cop_l_x_m", "mtg_hip_r_Nm"} <= set(written.columns)
    for name, trial in table.groupby("trial"):
        mot, _ = read_opensim_table(out / f"{name}_ground_reactions.mot")
        assert list(mot.columns) == ["time"] + [f"{p}{s}" for p in ("ground_", "1_ground_")
                                                for s in GROUND_REACTION_SUFFIXES]
        np.testing.assert_allclose(mot.ground_force_vy, trial.grf_r_fz_N)  # OpenSim's y is up
        np.testing.assert_allclose(mot["1_ground_force_px"], trial.cop_l_x_m.fillna(0.0))


def test_opensim_reads_the_ground_reactions(pair, tmp_path):
    opensim = pytest.importorskip("opensim")
    table, outcomes = pair
    write_reproduction(tmp_path / "out", ONE_FIGURE, table, {"recorded_trials": outcomes})
    name = table.trial.iloc[0]
    loads = opensim.TimeSeriesTable(str(tmp_path / "out" / f"{name}_ground_reactions.mot"))
    np.testing.assert_allclose(loads.getDependentColumn("1_ground_force_vy").to_numpy(),
                               table[table.trial == name].grf_l_fz_N)


def test_figure_is_ready_for_a_paper(pair):
    table, _ = pair
    figure = balance_com_cop_figure(table, ["fig_0.4_assisted"], ["fig_0.4_unassisted"])
    ax = figure.axes[0]
    assert [t.get_text() for t in ax.texts if t.get_text() == "A"] == ["A"]  # panel letter
    assert "12 cm backward platform translation at t = 0.5 s" in figure.get_suptitle()
    onset = [line for line in ax.lines if line.get_label() == "perturbation onset"]
    assert len(onset) == 1 and onset[0].get_xdata()[0] == pytest.approx(0.5)
    drawn = {line.get_label(): (line.get_color(), line.get_linestyle()) for line in ax.lines
             if line.get_label() in {s["label"] for s in BALANCE_STYLE.values()}}
    assert len(drawn) == 4 and len(set(drawn.values())) == 4  # COM and COP of both cases, each its own style
    low, high = ax.get_ylim()
    for line in ax.lines:  # every sample inside the axes: no curve clipped, the fall's included
        y = np.asarray(line.get_ydata(), float)
        assert np.all((y[np.isfinite(y)] >= low) & (y[np.isfinite(y)] <= high)), line.get_label()
    figure.canvas.draw()
    legend = figure.legends[0].get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # beside the data, not on it
