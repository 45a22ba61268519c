"""The whole-body human built from an imported OpenSim model (``anthropometry="opensim:subject01"``,
hexo_drake.models.imported_segments): the segment mapping against a hand computation from the shipped JSON,
quiet standing in the exoskeleton (vertical GRF = weight), and the balance study's trial runner on it."""

import json
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from hexo_drake.errors import HexoInputError
from hexo_drake.models.imported_segments import imported_human
from hexo_drake.models.opensim_import import SHIPPED_MODELS
from hexo_drake.models.seated_knee import STANDARD_GRAVITY
from hexo_drake.models.subject import Subject, load_subject
from hexo_drake.models.whole_body import HUMAN_JOINTS, WholeBodyConfig, build_whole_body
from test_whole_body import _check_standing

MODEL = "opensim:subject01"
SUBJECT01 = Subject(name="subject01", mass_kg=72.6, height_m=1.80, sex="male")
"""72.6 kg: the model's total (OpenSim's Scale tool preserves the subject's mass). The stature is not in the
model: ASSUMED 1.80 m (gait2392's); it scales only the MTGs' strength."""


@pytest.fixture(scope="module")
def data():
    return json.loads(SHIPPED_MODELS["subject01"].read_text())


def _hermite(function: dict, q: float) -> float:
    """A stored SimmSpline at q, by hand: the cubic Hermite piece between the bracketing knots."""
    x, y, m = function["x"], function["y"], function["dydx"]
    i = max(k for k in range(len(x) - 1) if x[k] <= q)
    h = x[i + 1] - x[i]
    t = (q - x[i]) / h
    return ((2 * t**3 - 3 * t**2 + 1) * y[i] + (t**3 - 2 * t**2 + t) * h * m[i] + (-2 * t**3 + 3 * t**2) * y[i + 1]
            + (t**3 - t**2) * h * m[i + 1])


def _by_hand(data: dict) -> dict:
    """Body origins in their segment's frame at the default pose (every angle 0, all frames aligned: checked),
    then mass, COM and inertia about the COM of each merged segment by the parallel-axis theorem."""
    joints = {j["child"]: j for j in data["joints"]}
    for joint in data["joints"]:
        assert joint["parent_offset"]["orientation_rad"] == [0.0, 0.0, 0.0] or np.allclose(
            joint["parent_offset"]["orientation_rad"], 0.0)
    for name, c in data["coordinates"].items():
        assert c["default"] == 0.0 or name in ("pelvis_tx", "pelvis_ty")
    offset = {child: np.array(j["parent_offset"]["translation_m"]) for child, j in joints.items()}
    axes = {a["name"]: a["function"] for a in joints["tibia_r"]["axes"]}
    knee = np.array([_hermite(axes["translation1"], 0.0), _hermite(axes["translation2"], 0.0), 0.0])
    origin = {"hat": {"pelvis": np.zeros(3), "torso": offset["torso"]},
              "thigh": {"femur_r": np.zeros(3)}, "shank": {"tibia_r": np.zeros(3)},
              "foot": {"talus_r": np.zeros(3), "calcn_r": offset["calcn_r"],
                       "toes_r": offset["calcn_r"] + offset["toes_r"]}}
    out = {}
    for segment, members in origin.items():
        bodies = [data["bodies"][b] for b in members]
        masses = np.array([b["mass_kg"] for b in bodies])
        coms = np.array([p + b["com_m"] for p, b in zip(members.values(), bodies)])
        com = masses @ coms / masses.sum()
        inertia = np.zeros((3, 3))
        for m, c, b in zip(masses, coms, bodies):
            xx, yy, zz, xy, xz, yz = b["inertia_kg_m2"]
            d = c - com
            inertia += np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]) + m * (d @ d * np.eye(3) - np.outer(d, d))
        out[segment] = (masses.sum(), com, inertia)
    distal = {"hat": offset["femur_r"], "thigh": knee, "shank": offset["talus_r"], "foot": None}
    return out, distal


def test_segments_are_the_models_bodies_merged(data):
    human = imported_human(MODEL)
    total = sum(b["mass_kg"] for b in data["bodies"].values())
    s = human.segments
    assert human.total_mass_kg == pytest.approx(total, rel=1e-15) and total == pytest.approx(72.6, rel=1e-12)
    mapped = s["hat"].mass_kg + 2 * sum(s[k].mass_kg for k in ("thigh", "shank", "foot"))
    assert mapped == pytest.approx(total, rel=1e-14)
    assert human.bodies == {"hat": ("pelvis", "torso"), "thigh": ("femur_r",), "shank": ("tibia_r",),
                            "foot": ("calcn_r", "talus_r", "toes_r")}
    expected, distal = _by_hand(data)
    for key, (mass, com, inertia) in expected.items():
        assert s[key].mass_kg == pytest.approx(mass, rel=1e-14), key
        np.testing.assert_allclose(s[key].com_m, com, rtol=0, atol=1e-15, err_msg=key)
        np.testing.assert_allclose(s[key].inertia_about_com_kg_m2, inertia, rtol=0, atol=1e-15, err_msg=key)
        if distal[key] is None:
            assert s[key].distal_joint_m is None
        else:
            np.testing.assert_allclose(s[key].distal_joint_m, distal[key], rtol=0, atol=1e-15, err_msg=key)
    # The merge matters: the HAT's and the foot's COMs are not any one body's, and the parallel-axis terms are
    # most of the HAT's pitch inertia.
    assert s["hat"].inertia_about_com_kg_m2[2, 2] > 1.5 * sum(data["bodies"][b]["inertia_kg_m2"][2]
                                                           for b in ("pelvis", "torso"))


def test_knee_pin_sits_at_the_default_knee_centre_and_its_deviation_is_reported(data):
    """The pin is the coupled knee's centre at knee_angle 0; the reported 0-90° deviation (module doc: 22.7 mm)
    is the spline's displacement at 90°, where it is largest, computed here by hand."""
    human = imported_human(MODEL)
    axes = {a["name"]: a["function"] for a in next(j for j in data["joints"] if j["name"] == "knee_r")["axes"]}
    at = [np.array([_hermite(axes["translation1"], q), _hermite(axes["translation2"], q)]) for q in (0.0, -math.pi / 2)]
    assert human.knee_angle_rad == 0.0
    assert human.knee_centre_deviation_m == pytest.approx(np.linalg.norm(at[1] - at[0]), rel=1e-9)
    assert round(human.knee_centre_deviation_m * 1e3, 1) == 22.7


def test_plant_carries_the_imported_human_and_fits_the_exo_to_it(data):
    wb = build_whole_body(SUBJECT01, WholeBodyConfig(anthropometry=MODEL))
    plant = wb.plant
    context = plant.CreateDefaultContext()
    # 9 significant digits in the URDF text
    assert plant.CalcTotalMass(context, [wb.human]) == pytest.approx(72.6, rel=1e-7)
    # Whole-model COM of the OpenSim default pose, by hand (both legs), in world axes about the hip midpoint.
    expected, distal = _by_hand(data)
    hip = distal["hat"] * [1.0, 1.0, 0.0]
    moment = expected["hat"][0] * (expected["hat"][1] - hip)
    thigh = distal["hat"] - hip
    for side in (1.0, -1.0):
        S = np.array([1.0, 1.0, side])
        for key, origin in (("thigh", thigh), ("shank", thigh + distal["thigh"]),
                            ("foot", thigh + distal["thigh"] + distal["shank"])):
            moment += expected[key][0] * S * (origin + expected[key][1])
    com_osim = moment / 72.6
    plant.GetJointByName("pelvis_z", wb.human).set_translation(context, 1.0)
    com = plant.CalcCenterOfMassPositionInWorld(context, [wb.human])
    np.testing.assert_allclose(com, [com_osim[0], -com_osim[2], com_osim[1] + 1.0], atol=1e-7)
    # The exoskeleton's links and cuffs take the imported segment lengths.
    knee_world = np.array([distal["thigh"][0], 0.0, distal["thigh"][1]])
    ankle_world = np.array([distal["shank"][0], 0.0, distal["shank"][1]])
    for name, expected_offset in (("exo_knee_r", knee_world), ("exo_ankle_r", ankle_world),
                                  ("knee_r", knee_world), ("ankle_r", ankle_world)):
        joint = plant.GetJointByName(name)
        np.testing.assert_allclose(joint.frame_on_parent().GetFixedPoseInBodyFrame().translation(), expected_offset,
                                   atol=1e-9, err_msg=name)
    hip_y = plant.GetJointByName("exo_hip_r").frame_on_parent().GetFixedPoseInBodyFrame().translation()[1]
    assert hip_y == pytest.approx(-(distal["hat"][2] + wb.config.exo.lateral_offset_m), abs=1e-9)
    thigh_cuff = next(c for c in wb.cuffs if c.name == "thigh_cuff_r")
    np.testing.assert_allclose(thigh_cuff.point_in_human_m, 0.5 * knee_world, atol=1e-12)
    assert wb.geometry.knee_in_thigh_m == pytest.approx(knee_world, abs=1e-15)
    # Its own landmarks, not the built-in human's for this subject.
    builtin = build_whole_body(SUBJECT01).geometry
    assert abs(wb.geometry.knee_in_thigh_m[2] - builtin.knee_in_thigh_m[2]) > 0.05


def test_quiet_standing_weight_equals_vertical_ground_reaction():
    """Standing on the balance study's plant (human + passive exoskeleton, compliant cuffs, heel/toe contact on
    the platform). After 2.5 s of settling, sampled at every 5 ms SAP step over the last 0.5 s:

    - per step, vertical momentum balance F_z − W = M Δv̄_z / h holds to SAP's solver tolerance (< 1e-6 W), so
      the time-averaged GRF differs from the weight by exactly M Δv̄_z / T over the window;
    - the settled COM's vertical velocity changes by < 0.5 mm/s over T = 0.5 s, which bounds that difference by
      0.5e-3 / (g T) = 1.0e-4 of the weight: the tolerance asserted (measured: the mean 2.3e-6 of the
      weight, each step within 4e-5, the balance residual 5 µN);
    - the built-in test's checks: COP and COM inside the support polygon, mean GRF within 0.5 %;
    - no fall: the pelvis drops < 2 cm, no plate heel or toe lifts by 1 mm, the joints stay within 0.05 rad."""
    wb = build_whole_body(SUBJECT01, WholeBodyConfig(anthropometry=MODEL))
    plant, h = wb.plant, wb.config.time_step_s
    instances = [wb.human, wb.exo]
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(), instances)
    assert mass == pytest.approx(72.6 + wb.config.exo.total_mass_kg, rel=1e-7)
    weight = mass * STANDARD_GRAVITY
    context = wb.standing_context()
    q0 = plant.GetPositions(plant.GetMyContextFromRoot(context)).copy()
    simulator = Simulator(wb.diagram, context)
    simulator.Initialize()
    log = wb.sample(simulator, 2.5, 0.01, ("plant_state", "ground_reaction", "support_polygon", "cuff_forces"))
    assert _check_standing(wb, log) == pytest.approx(weight, rel=1e-12)

    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    port = wb.diagram.GetOutputPort("ground_reaction")
    force, velocity, states = [], [], []
    for k in range(int(round(0.5 / h)) + 1):
        simulator.AdvanceTo(2.5 + k * h + h / 2)  # mid-step: each sample is one step's contact force and result
        force.append(port.Eval(simulator.get_context())[1])
        velocity.append(plant.CalcCenterOfMassTranslationalVelocityInWorld(plant_context, instances)[2])
        states.append(plant.GetPositions(plant_context).copy())
    force, velocity = np.array(force), np.array(velocity)
    balance = force[1:] - weight - mass * np.diff(velocity) / h
    assert np.abs(balance).max() < 1e-6 * weight
    window = 0.5
    assert abs(velocity[-1] - velocity[0]) < 0.5e-3
    assert abs(force[1:].mean() - weight) / weight < 0.5e-3 / (STANDARD_GRAVITY * window)

    pelvis_z = plant.GetJointByName("pelvis_z", wb.human).position_start()
    joints = [plant.GetJointByName(n, wb.human).position_start() for n in HUMAN_JOINTS]
    for q in states:
        _assert_plates_on_the_ground(wb, q)
        assert q[pelvis_z] > q0[pelvis_z] - 0.02
        np.testing.assert_allclose(q[joints], q0[joints], atol=0.05)


def _assert_plates_on_the_ground(wb, q) -> None:
    """The exoskeleton's foot plates' heel and toe sole points (the imported feet's) within 1 mm of the ground at
    positions ``q``."""
    plant, g = wb.plant, wb.geometry
    work = plant.CreateDefaultContext()
    plant.SetPositions(work, q)
    z = -g.ankle_height_m - wb.config.exo.foot_plate_thickness_m
    for side, y in (("r", 0.06), ("l", -0.06)):
        frame = plant.GetBodyByName(f"exo_foot_{side}", wb.exo).body_frame()
        for x in (g.heel_x_m, g.toe_x_m):
            assert plant.CalcPointsPositions(work, frame, [x, y, z], plant.world_frame())[2, 0] < 1e-3


@pytest.fixture(scope="module")
def balance_trial(tmp_path_factory):
    from hexo_drake.studies.balance import BalanceScenario, build_balance_diagram, simulate_trial

    path = tmp_path_factory.mktemp("subject") / "subject01.yaml"
    path.write_text(f"name: subject01\nmass_kg: {SUBJECT01.mass_kg}\nheight_m: {SUBJECT01.height_m}\nsex: male\n")
    scenario = BalanceScenario(subject=str(path), anthropometry=MODEL, duration_s=2.0, workers=1)
    result = simulate_trial(scenario, 1.0, False, None)
    return build_balance_diagram(scenario, 1.0, False, None).wb, result


def test_balance_trial_runs_on_the_imported_human(balance_trial):
    """The balance study's runner takes the imported human through its scenario's ``anthropometry`` (and a
    subject of the model's mass): a short unperturbed trial with postural control and a passive exoskeleton ends
    recovered; the plates' true heel and toe points (the imported feet) stay on the platform."""
    wb, result = balance_trial
    assert result.outcome["recovered"] and result.outcome["fall_reason"] == ""
    assert wb.config.anthropometry == MODEL and wb.subject.mass_kg == 72.6
    assert result.outcome["peak_com_excursion_m"] < 0.01
    columns = [f"q{i}" for i in range(wb.plant.num_positions())]
    for q in result.frame[columns].to_numpy()[::10]:
        _assert_plates_on_the_ground(wb, q)


def test_balance_foot_lift_is_measured_on_the_imported_feet(balance_trial):
    """At rest the reported foot lift is the plates' contact compression (< 2 mm, balance.FallCriteria), not the
    5.2 mm by which the built-in foot of a 1.80 m subject is shallower than subject01's."""
    _, result = balance_trial
    assert np.abs(result.frame.foot_lift_m).max() < 2e-3


def test_imported_anthropometry_is_checked():
    with pytest.raises(HexoInputError, match="anthropometry"):
        WholeBodyConfig(anthropometry="subject01")
    with pytest.raises(HexoInputError, match="anthropometry"):
        WholeBodyConfig(anthropometry="opensim:")
    with pytest.raises(HexoInputError, match="expected an OpenSim"):
        build_whole_body(SUBJECT01, WholeBodyConfig(anthropometry="opensim:nonsense"))
    with pytest.raises(HexoInputError, match="72.6 kg"):
        build_whole_body(load_subject("borgonovi2021"), WholeBodyConfig(anthropometry=MODEL))


def test_cli_body_urdf_builds_the_imported_human(tmp_path, capsys):
    """``hexo body urdf --anthropometry opensim:subject01`` with a subject of the model's mass writes the human
    and the exo fitted to it; another mass, or an unknown anthropometry, is one line and exit 2."""
    from hexo_drake.cli import main

    subject = tmp_path / "s01.yaml"
    subject.write_text("name: s01\nmass_kg: 72.6\nheight_m: 1.80\n")
    assert main(["body", "urdf", "--subject", str(subject), "--anthropometry", "opensim:subject01",
                 "--out-dir", str(tmp_path / "urdf")]) == 0
    assert sorted(p.name for p in (tmp_path / "urdf").iterdir()) == ["exo_h3_s01.urdf", "human_s01.urdf"]
    assert main(["body", "urdf", "--anthropometry", "opensim:subject01", "--out-dir", str(tmp_path / "x")]) == 2
    assert "72.6 kg" in capsys.readouterr().err
    assert main(["body", "urdf", "--anthropometry", "bogus", "--out-dir", str(tmp_path / "y")]) == 2
    assert "opensim:MODEL" in capsys.readouterr().err


def test_cli_model_option_is_the_opensim_anthropometry(tmp_path, capsys):
    """``--model subject01`` on ``hexo body urdf`` writes what ``--anthropometry opensim:subject01`` writes; both at
    once is one line and exit 2; ``hexo reproduce balance --model`` of a missing file is one line, exit 2, no
    results folder."""
    from hexo_drake.cli import main

    subject = tmp_path / "s01.yaml"
    subject.write_text("name: s01\nmass_kg: 72.6\nheight_m: 1.80\n")
    assert main(["body", "urdf", "--subject", str(subject), "--model", "subject01", "--out-dir", str(tmp_path / "a")]) == 0
    assert main(["body", "urdf", "--subject", str(subject), "--anthropometry", "opensim:subject01",
                 "--out-dir", str(tmp_path / "b")]) == 0
    for name in ("human_s01.urdf", "exo_h3_s01.urdf"):
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text()
    assert main(["body", "urdf", "--subject", str(subject), "--model", "subject01", "--anthropometry", "de_leva",
                 "--out-dir", str(tmp_path / "c")]) == 2
    assert "give --model or --anthropometry, not both" in capsys.readouterr().err
    assert main(["reproduce", "balance", "--model", str(tmp_path / "missing.osim"), "--out", str(tmp_path / "bal")]) == 2
    assert "missing.osim: no such file" in capsys.readouterr().err
    assert not (tmp_path / "bal").exists()
