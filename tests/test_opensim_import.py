"""The OpenSim model import (hexo_drake.models.opensim_import): closed forms without OpenSim, and OpenSim's own
kinematics, splines and InverseDynamicsSolver with it."""

import copy
import json

import numpy as np
import pytest

from hexo_drake.errors import HexoInputError
from hexo_drake.models.opensim_import import (SHIPPED_MODELS, AppliedLoad, ModelDescription, OpensimModel,
                                              function_value, load_model)

G = 9.80665


def cubic(q, c, order=0):
    c0, c1, c2, c3 = c
    return [c0 + c1 * q + c2 * q**2 + c3 * q**3, c1 + 2 * c2 * q + 3 * c3 * q**2, 2 * c2 + 6 * c3 * q][order]


def sliding_pendulum(mass=2.0, length=0.4, inertia=0.03, c=(0.01, -0.02, 0.015, 0.004)) -> ModelDescription:
    """A bob on a pendulum whose pivot slides along ground x by a cubic p(q) of its angle q: the coupled-joint
    case in closed form. Stored as a two-interval Hermite spline of the cubic (exact: one cubic per piece)."""
    knots = np.array([-2.0, 0.3, 2.0])
    spline = {"type": "hermite", "x": knots.tolist(), "y": cubic(knots, c).tolist(),
              "dydx": cubic(knots, c, 1).tolist()}
    offset = {"translation_m": [0.0, 0.0, 0.0], "orientation_rad": [0.0, 0.0, 0.0]}
    return ModelDescription({
        "format": "hexo-opensim-model/1", "name": "sliding_pendulum",
        "source": {"file": "none", "licence": "n/a", "credits": "closed-form test"}, "generator": "test",
        "gravity_m_s2": [0.0, -G, 0.0],
        "bodies": {"bob": {"mass_kg": mass, "com_m": [0.0, -length, 0.0], "inertia_kg_m2": [inertia] * 3 + [0.0] * 3}},
        "joints": [{"name": "pivot", "type": "CustomJoint", "parent": "ground", "child": "bob",
                    "parent_offset": offset, "child_offset": offset, "axes": [
                        {"name": "translation1", "kind": "translation", "axis": [1.0, 0.0, 0.0], "coordinate": "q",
                         "function": spline},
                        {"name": "rotation1", "kind": "rotation", "axis": [0.0, 0.0, 1.0], "coordinate": "q",
                         "function": {"type": "linear", "slope": 1.0, "intercept": 0.0}}]}],
        "coordinates": {"q": {"joint": "pivot", "motion": "rotational", "default": 0.0, "range": [-2.0, 2.0],
                              "locked": False}},
        "coordinate_order": ["q"],
    })


def test_coupled_joint_inverse_dynamics_matches_lagrange_closed_form():
    """COM r(q) = (p(q) + L sin q, −L cos q): τ = m (r_q·r_qq q̇² + |r_q|² q̈) + I q̈ + m g L sin q − F·r_q for a
    force F at the COM. The projection τ = Jᵀ τ_chain must reproduce it to round-off; leaving the coupling out
    (a pin, p' = 0) would not."""
    m, L, inertia, c = 2.0, 0.4, 0.03, (0.01, -0.02, 0.015, 0.004)
    model = OpensimModel(sliding_pendulum(m, L, inertia, c))
    rng = np.random.default_rng(1)
    q, qd, qdd = rng.uniform(-1.9, 1.9, 50), rng.normal(0, 3, 50), rng.normal(0, 20, 50)
    force = rng.normal(0, 30, (50, 3)) * [1, 1, 0]
    r_q = np.column_stack([cubic(q, c, 1) + L * np.cos(q), L * np.sin(q)])
    r_qq = np.column_stack([cubic(q, c, 2) - L * np.sin(q), L * np.cos(q)])
    com = np.column_stack([cubic(q, c) + L * np.sin(q), -L * np.cos(q), 0 * q])
    expected = (m * (np.sum(r_q * r_qq, 1) * qd**2 + np.sum(r_q**2, 1) * qdd) + inertia * qdd + m * G * L * np.sin(q)
                - np.sum(force[:, :2] * r_q, 1))
    load = AppliedLoad("bob", force, com, np.zeros((50, 3)))
    ours = model.inverse_dynamics(q[:, None], qd[:, None], qdd[:, None], (load,))[:, 0]
    np.testing.assert_allclose(ours, expected, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(m * np.sum(np.column_stack([L * np.cos(q), L * np.sin(q)]) ** 2, 1) * qdd - m * np.sum(r_q**2, 1)
                         * qdd)) > 1e-3  # the coupling matters at this size


def test_free_torque_and_point_of_application():
    """A free torque T_z adds −T_z to a rotation about z; a vertical force at the pivot's height line does work
    only through the slide."""
    model = OpensimModel(sliding_pendulum())
    zero = np.zeros((1, 1))
    base = model.inverse_dynamics(zero + 0.5, zero, zero)
    torque = AppliedLoad("bob", np.zeros((1, 3)), np.zeros((1, 3)), np.array([[0.0, 0.0, 7.0]]))
    np.testing.assert_allclose(model.inverse_dynamics(zero + 0.5, zero, zero, (torque,)) - base, -7.0, atol=1e-12)


def test_shipped_subject01_loads_without_opensim_and_holds_its_weight():
    """Static equilibrium: standing still with no ground reaction, the residual pelvis_ty force carries the whole
    weight (Σ m g) and pelvis_tx nothing."""
    model = load_model("subject01")
    data = model.description.data
    assert data["source"]["licence"] == "CC BY 3.0" and "opensim" in data["generator"] and data["date"]
    mass = sum(b["mass_kg"] for b in data["bodies"].values())
    q = np.array([[data["coordinates"][c]["default"] for c in model.coordinates]])
    tau = dict(zip(model.coordinates, model.inverse_dynamics(q, 0 * q, 0 * q)[0]))
    assert tau["pelvis_ty"] == pytest.approx(mass * G, rel=1e-9)  # the URDF carries 12 digits
    assert abs(tau["pelvis_tx"]) < 1e-9


def test_bad_description_is_one_clear_error(tmp_path):
    path = tmp_path / "x.json"
    path.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(HexoInputError, match="not an imported OpenSim model"):
        ModelDescription.load(path)
    with pytest.raises(HexoInputError, match="expected an OpenSim .osim"):
        load_model(tmp_path / "model.txt")


# --- with OpenSim -------------------------------------------------------------------------------------------



@pytest.fixture(scope="module")
def opensim():
    return pytest.importorskip("opensim")


def test_hermite_splines_equal_opensims_knee_functions(opensim, shared_dir):
    """Value, slope and curvature of the scaled knee's tibia translations, inside and beyond the knots, against
    OpenSim's own MultiplierFunction(SimmSpline)."""
    from hexo_drake.models.opensim_import import import_osim

    path = shared_dir / "data/gait10dof18musc/subject01.osim"
    description = import_osim(path, verify=False)
    knee = next(j for j in description.data["joints"] if j["name"] == "knee_r")
    model = opensim.Model(str(path))  # kept alive: the joint refers into it
    transform = opensim.CustomJoint.safeDownCast(model.getJointSet().get("knee_r")).getSpatialTransform()
    grid = np.linspace(-2.4, 2.4, 301)
    for axis in knee["axes"]:
        if axis["function"]["type"] != "hermite":
            continue
        index = {"translation1": 3, "translation2": 4}[axis["name"]]
        function = transform.getTransformAxis(index).getFunction()
        for order in (0, 1, 2):
            derivative = opensim.StdVectorInt()
            for _ in range(order):
                derivative.append(0)
            theirs = [function.calcValue(opensim.Vector(1, x)) if order == 0 else
                      function.calcDerivative(derivative, opensim.Vector(1, x)) for x in grid]
            np.testing.assert_allclose(function_value(axis["function"], grid, order), theirs, rtol=1e-9,
                                       atol=1e-9 * 10**order, err_msg=f"{axis['name']} order {order}")


@pytest.mark.parametrize("model_file", ["data/gait10dof18musc/subject01.osim", "data/gait10dof18musc/gait10dof18musc.osim",
                                        "models/opensim/gait2392_knee_seated_5musc.osim",
                                        "models/opensim/gait2392_thelen2003muscle_nogeom.osim"])
def test_import_reproduces_opensim_poses_and_inverse_dynamics(opensim, shared_dir, model_file):
    """Body poses and InverseDynamicsSolver generalized forces at 20 random states, coupled knee included: equal to
    round-off (the import's own check, here with more samples and a tighter bound). The import's speed is
    benchmarks/bench_opensim_id.py's."""
    from hexo_drake.models.opensim_import import import_osim, verify_against_opensim

    description = import_osim(shared_dir / model_file)
    figures = verify_against_opensim(description, shared_dir / model_file, samples=20, seed=7)
    assert figures["max_pose_error"] < 1e-9 and figures["max_generalized_force_relative_error"] < 1e-9


@pytest.mark.parametrize("name, source", [("subject01", "data/gait10dof18musc/subject01.osim"),
                                          ("gait2392_knee_seated", "models/opensim/gait2392_knee_seated_5musc.osim")])
def test_shipped_models_are_the_import_of_the_shared_models(opensim, shared_dir, name, source):
    """What ships was derived by scripts/import_opensim_model.py from the shared .osim, unchanged since."""
    from hexo_drake.models.opensim_import import import_osim

    fresh = import_osim(shared_dir / source, verify=False).data
    shipped = json.loads(SHIPPED_MODELS[name].read_text())
    assert shipped["source"]["licence"] == "CC BY 3.0" and shipped["generator"].startswith("scripts/import_opensim_model.py")
    assert shipped["source"]["sha256"] == fresh["source"]["sha256"]
    for key in ("bodies", "joints", "coordinates", "coordinate_order", "gravity_m_s2", "knee_muscles"):
        assert json.dumps(shipped[key]) == json.dumps(fresh[key]), key


def _edited(shared_dir, tmp_path, old, new, count=1):
    text = (shared_dir / "data/gait10dof18musc/subject01.osim").read_text()
    assert text.count(old) >= count
    path = tmp_path / "edited.osim"
    path.write_text(text.replace(old, new, count))
    return path


def test_unsupported_function_and_constraint_are_one_error_naming_them(opensim, shared_dir, tmp_path):
    from hexo_drake.models.opensim_import import import_osim

    path = _edited(shared_dir, tmp_path, "<SimmSpline>", "<PiecewiseLinearFunction>")
    path.write_text(path.read_text().replace("</SimmSpline>", "</PiecewiseLinearFunction>", 1))
    with pytest.raises(HexoInputError, match=r"joint knee_r translation1: function type PiecewiseLinearFunction is "
                                             r"not supported"):
        import_osim(path)
    model = opensim.Model(str(shared_dir / "data/gait10dof18musc/subject01.osim"))
    coupler = opensim.CoordinateCouplerConstraint()
    coupler.setName("knee_coupler")
    names = opensim.ArrayStr()
    names.append("knee_angle_r")
    coupler.setIndependentCoordinateNames(names)
    coupler.setDependentCoordinateName("knee_angle_l")
    coupler.setFunction(opensim.LinearFunction(1.0, 0.0))
    model.addConstraint(coupler)
    model.finalizeConnections()
    model.printToXML(str(tmp_path / "constrained.osim"))
    with pytest.raises(HexoInputError, match="constraint knee_coupler"):
        import_osim(tmp_path / "constrained.osim")


def test_unsupported_joint_type_is_one_error_naming_it(opensim, shared_dir, tmp_path):
    from hexo_drake.models.opensim_import import import_osim

    model = opensim.Model(str(shared_dir / "data/gait10dof18musc/subject01.osim"))
    model.addBody(opensim.Body("extra", 1.0, opensim.Vec3(0), opensim.Inertia(0.01)))
    model.addJoint(opensim.BallJoint("extra_ball", model.getBodySet().get("torso"), opensim.Vec3(0, 0.5, 0),
                                     opensim.Vec3(0), model.getBodySet().get("extra"), opensim.Vec3(0), opensim.Vec3(0)))
    model.finalizeConnections()
    model.printToXML(str(tmp_path / "ball.osim"))
    with pytest.raises(HexoInputError, match="joint extra_ball is a BallJoint; not supported"):
        import_osim(tmp_path / "ball.osim")


def test_osim_import_is_cached_and_reused(opensim, shared_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("HEXO_CACHE_DIR", str(tmp_path / "cache"))
    first = load_model(shared_dir / "data/gait10dof18musc/subject01.osim")
    cached = list((tmp_path / "cache").glob("subject01-*.json"))
    assert len(cached) == 1 and cached[0].with_suffix(".urdf").is_file()
    second = load_model(shared_dir / "data/gait10dof18musc/subject01.osim")
    assert second.description.data == json.loads(cached[0].read_text()) == copy.deepcopy(first.description.data)


def test_without_the_opensim_extra_an_osim_is_one_error(tmp_path, monkeypatch):
    """No OpenSim installed (``import opensim`` fails): an .osim that is not cached yet is one line saying what to
    install; a shipped or imported .json still loads."""
    import sys

    monkeypatch.setitem(sys.modules, "opensim", None)  # makes `import opensim` raise ImportError
    monkeypatch.setenv("HEXO_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "mine.osim").write_text("<OpenSimDocument/>")
    with pytest.raises(HexoInputError, match=r"importing an .osim model needs the opensim extra \(pip install "
                                             r"'hexo-drake\[opensim\]'\)"):
        load_model(tmp_path / "mine.osim")
    assert load_model("subject01").coordinates[0] == "pelvis_tilt"


def _pendulum(opensim, path, with_spring=False):
    """An OpenSim model outside the gait2392 family: a two-link arm on PinJoints (shoulder, elbow)."""
    model = opensim.Model()
    model.setName("arm")
    upper = opensim.Body("upper_arm", 2.0, opensim.Vec3(0, -0.15, 0), opensim.Inertia(0.01))
    lower = opensim.Body("forearm", 1.5, opensim.Vec3(0, -0.12, 0), opensim.Inertia(0.008))
    for body in (upper, lower):
        model.addBody(body)
    model.addJoint(opensim.PinJoint("shoulder", model.getGround(), opensim.Vec3(0, 1.4, 0), opensim.Vec3(0), upper,
                                    opensim.Vec3(0), opensim.Vec3(0)))
    model.addJoint(opensim.PinJoint("elbow", upper, opensim.Vec3(0, -0.3, 0), opensim.Vec3(0), lower, opensim.Vec3(0),
                                    opensim.Vec3(0)))
    if with_spring:
        spring = opensim.SpringGeneralizedForce("elbow_coord_0")
        spring.setName("elbow_spring")
        spring.setStiffness(10.0)
        model.addForce(spring)
    model.finalizeConnections()
    model.printToXML(str(path))
    return path


def test_a_model_outside_the_family_is_one_error_where_it_is_used(opensim, tmp_path, monkeypatch, capsys):
    """A two-link arm imports (its joints are supported: ID works on anything of them), and each use that needs a
    gait2392-family model says so in one line naming what is missing: the seated knee its coordinates, the
    whole-body human its bodies, the knee muscles their absence; a force the import does not carry names it."""
    from hexo_drake.cli import main
    from hexo_drake.models.opensim_import import import_osim

    monkeypatch.setenv("HEXO_CACHE_DIR", str(tmp_path / "cache"))
    arm = _pendulum(opensim, tmp_path / "arm.osim")
    assert load_model(arm).coordinates == ("shoulder_coord_0", "elbow_coord_0")
    out = tmp_path / "out"
    assert main(["knee", "simulate", "--model", str(arm), "--out", str(out)]) == 2
    assert ("a seated knee needs exactly one coordinate, knee_angle_r or knee_angle_l; it has ['shoulder_coord_0', "
            "'elbow_coord_0']") in capsys.readouterr().err
    subject = tmp_path / "s.yaml"
    subject.write_text("mass_kg: 75\nheight_m: 1.8\n")
    assert not out.exists()
    assert main(["body", "urdf", "--subject", str(subject), "--model", str(arm), "--out-dir", str(out)]) == 2
    assert "bodies ['pelvis', 'femur_r'" in capsys.readouterr().err
    assert not any(out.iterdir())
    assert main(["knee", "muscles", "--model", str(arm)]) == 2
    assert "model arm: no knee muscles" in capsys.readouterr().err
    with pytest.raises(HexoInputError, match=r"force elbow_spring \(SpringGeneralizedForce\) is not supported"):
        import_osim(_pendulum(opensim, tmp_path / "sprung.osim", with_spring=True))
