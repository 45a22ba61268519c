"""The balance envelope through the sweep runner (hexo_drake.studies.balance_envelope): the scan-then-bisect
search to the resolution, resumable trial folders, the sensitivity table; then (slow) the default scenario's
envelope: smaller at lower strength or its binding constraint named, assistance never worse and better for
the 70 % and 40 % users' translations."""

import dataclasses
import math

import pytest

import hexo_drake.studies.balance_envelope as envelope
from hexo_drake.errors import HexoInputError
from hexo_drake.studies.balance import BalanceScenario, EnvelopeSettings, SensitivitySettings, TrialResult, binding_table


def _fake(edge_of):
    """A simulate_trial whose outcome is recovered iff the size is below ``edge_of(scenario, strength)``; counts
    its calls."""
    calls = []

    def simulate(scenario, strength, assisted, perturbation, record=False):
        size = abs(getattr(perturbation, "displacement_m", getattr(perturbation, "impulse_Ns", 0.0)))
        calls.append(size)
        ok = size < edge_of(scenario, strength)
        return TrialResult(None, {"recovered": ok, "first_binding_constraint": "" if ok else "mtg_saturation"})

    return simulate, calls


SCENARIO = BalanceScenario(workers=1, strength_factors=[1.0], envelope=EnvelopeSettings(kinds=["translation_backward"]))


def test_the_search_brackets_the_edge_to_the_resolution(monkeypatch, tmp_path):
    simulate, calls = _fake(lambda scenario, strength: 0.1234)
    monkeypatch.setattr(envelope, "simulate_trial", simulate)
    scenario = dataclasses.replace(SCENARIO, envelope=dataclasses.replace(SCENARIO.envelope, trials_dir=str(tmp_path)))
    limits = envelope.envelope_limits(scenario, progress=lambda message: None)
    assert len(limits) == 2  # unassisted, assisted
    for limit in limits:
        assert limit["monotonic"] and limit["recovered"] < 0.1234 <= limit["failed"]
        assert limit["failed"] - limit["recovered"] <= 0.005 + 1e-12
        assert limit["binding_at_failure"] == "mtg_saturation"
    # 4 scan sizes (0.08 … 0.32), then the 8 cm bracket halved to 0.5 cm: 4 bisections a cell
    assert len(calls) == 2 * (4 + math.ceil(math.log2(0.08 / 0.005)))


def test_a_rerun_resumes_from_the_finished_trials(monkeypatch, tmp_path):
    simulate, calls = _fake(lambda scenario, strength: 0.2)
    monkeypatch.setattr(envelope, "simulate_trial", simulate)
    scenario = dataclasses.replace(SCENARIO, envelope=dataclasses.replace(SCENARIO.envelope, trials_dir=str(tmp_path)))
    first = envelope.envelope_limits(scenario, progress=lambda message: None)
    ran = len(calls)
    again = envelope.envelope_limits(scenario, progress=lambda message: None)
    assert len(calls) == ran  # every trial read back from its run folder
    assert [lim["recovered"] for lim in again] == [lim["recovered"] for lim in first]
    assert len(list(tmp_path.glob("run_*"))) == ran  # one run folder a trial
    assert (tmp_path / "summary.csv").is_file()


def test_the_sensitivity_table_reports_the_edges_change(monkeypatch):
    """An edge that moves by 0.5 m per unit of COP cap and by 1 m per unit of strength, not with the delay."""
    def edge(scenario, strength):
        return 0.15 + 0.5 * (scenario.postural.cop_margin - 0.9) + 1.0 * (strength - 1.0)

    simulate, _ = _fake(edge)
    monkeypatch.setattr(envelope, "simulate_trial", simulate)
    scenario = dataclasses.replace(SCENARIO, sensitivity=SensitivitySettings(factors=["cop_cap", "delay", "strength"]))
    limits = envelope.envelope_limits(scenario, progress=lambda message: None)
    table = envelope.sensitivity_table(scenario, limits, progress=lambda message: None)
    assert len(table) == 2 * 3 * 2  # cells × factors × directions
    for _, row in table.iterrows():
        expected = {"cop_cap": 0.5, "delay": 0.0, "strength": 1.0}[row.factor] * (row.perturbed - row.nominal) * 100
        assert abs(row.change - expected) <= 0.5 + 1e-9, row.to_dict()  # within the 0.5 cm resolution
    assert "| cop_cap |" in envelope.sensitivity_markdown(table)


def test_bad_settings_are_refused():
    with pytest.raises(HexoInputError, match="resolution_m"):
        EnvelopeSettings(resolution_m=0.0)
    with pytest.raises(HexoInputError, match="factors"):
        SensitivitySettings(factors=["height"])
    with pytest.raises(HexoInputError, match="foot_length_m"):
        BalanceScenario(foot_length_m=0.02)


@pytest.fixture(scope="module")
def default_limits():
    """The default scenario's envelope (both kinds, 3 strengths, with and without assistance) on 2 workers."""
    return envelope.envelope_limits(BalanceScenario(workers=2), progress=lambda message: None)


def _edges(limits):
    return {(lim["kind"], lim["strength_factor"], lim["assisted"]): lim for lim in limits}


FOOT = ("postural_cop_cap", "foot_rotation")
"""The constraints of the foot: what bounds a user whose plantarflexors can load the foot beyond its edge (the 70 %
user's ≈ 90 N·m a leg at the reference posture, the foot ≈ 86 N·m quasi-statically)."""


@pytest.mark.slow
def test_default_envelope_is_smaller_at_lower_strength_or_bound_by_the_foot(default_limits):
    """Each kind's edge is strictly smaller at lower strength, or (where not) the stronger user's edge is set by the
    foot, not its muscles, and the two users' edges agree within two resolutions (the same foot bounds both);
    the 40 % user's unassisted edge is below the 100 % user's in every kind."""
    edges = _edges(default_limits)
    assert all(lim["monotonic"] for lim in default_limits)
    settings = BalanceScenario().envelope
    for kind in settings.kinds:
        for assisted in (False, True):
            for strong, weak in ((1.0, 0.7), (0.7, 0.4)):
                a, b = edges[kind, strong, assisted], edges[kind, weak, assisted]
                if a["recovered"] > b["recovered"]:
                    continue
                assert a["binding_at_failure"] in FOOT, (kind, assisted, strong, a["binding_at_failure"])
                assert b["recovered"] - a["recovered"] <= 2 * settings.resolution(kind) + 1e-9, (kind, assisted)
        assert edges[kind, 1.0, False]["recovered"] > edges[kind, 0.4, False]["recovered"]
    table = binding_table(default_limits)
    assert set(table) == {"translation_backward_cm", "push_forward_Ns"}
    assert table["translation_backward_cm"]["0.4"]["unassisted"] == "mtg_saturation"  # the weak user's muscles


@pytest.mark.slow
def test_default_assistance_never_hurts_and_helps_the_weaker_users(default_limits):
    edges = _edges(default_limits)
    for (kind, strength, assisted), lim in edges.items():
        if assisted:
            assert lim["recovered"] >= edges[kind, strength, False]["recovered"], (kind, strength)
    for strength in (0.7, 0.4):
        assisted = edges["translation_backward", strength, True]["recovered"]
        assert assisted > edges["translation_backward", strength, False]["recovered"], strength
