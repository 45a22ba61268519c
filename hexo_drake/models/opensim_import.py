"""Bring your own OpenSim model: a gait2392-family ``.osim`` (gait2392, gait2354, gait10dof18musc and their
scaled subjects) as a Drake MultibodyPlant for inverse dynamics, cached as JSON + URDF so that run time never
needs OpenSim.

Import (:func:`import_osim`, the ``opensim`` extra) reads bodies (mass, COM, inertia about the COM), joints
(parent and child offset frames, the CustomJoint spatial transform), coordinates (default, range, motion type)
and gravity with OpenSim's own API, and writes a :class:`ModelDescription` (JSON, format :data:`FORMAT`).
:class:`OpensimModel` builds the plant from it (through a URDF generated from the JSON) with numpy and Drake
only. Every import is checked against OpenSim on random states (:func:`verify_against_opensim`): body poses
and the generalized forces of OpenSim's ``InverseDynamicsSolver`` must agree to round-off, or the import fails
naming the joint.

Frames and signs — the one place they are stated for imported models: the plant lives in OpenSim's ground
frame (x forward, y up, z to the right; gravity along −y as the .osim says) and its generalized coordinates
are OpenSim's, in OpenSim's units and signs (radians for rotational coordinates, metres for translational
ones; ``knee_angle`` negative in flexion, ``hip_flexion`` and ``ankle_angle`` (dorsiflexion) positive, pelvis
tilt positive nose-up about +z). Generalized forces are OpenSim's too: the ``<coordinate>_moment`` (N·m) or
``<coordinate>_force`` (N) of OpenSim's inverse-dynamics tool.

Coupled joints (the knee): a CustomJoint's six transform axes are functions of its coordinates — in the
gait2392 knee (Yamaguchi & Zajac 1989, J Biomech 22:1-10; Delp et al. 1990, IEEE TBME 37:757-767) the tibia's
x and y translations are cubic splines of ``knee_angle``. Drake has no function-coupled joint, so each
non-constant axis becomes its own Drake joint in a chain (translations along the parent-frame axes first,
then the rotations, body-fixed, as Simbody's function-based mobilizer composes them), with massless links
between, and the coupling s = f(q) is imposed on the kinematics: ṡ = J q̇, s̈ = J q̈ + f''(q) q̇², J = diag
f'(q). By the principle of virtual work the generalized force on q is the chain's inverse dynamics projected
on the coupling Jacobian, τ_q = Jᵀ τ_s(s, ṡ, s̈): exact frame by frame, since the coupling's constraint
forces do no work along J. This is why the representation was chosen: it is OpenSim's joint, not an
approximation of it (a fixed or fitted axis is an approximation whose error is in the gravity term; see
``tests/test_opensim_knee_id.py``). Drake cannot integrate the chain with its spline coupling; the seated knee's
forward plant is its one coordinate with these exact coupled dynamics (:mod:`hexo_drake.models.coupled_knee`).

Splines: OpenSim's ``SimmSpline`` (and ``NaturalCubicSpline``) is a C¹ piecewise cubic with knots at its x
values; a cubic piece is fixed by its end values and slopes, so the import stores the knots, the values and
OpenSim's own slopes (``calcDerivative``) and evaluates the cubic Hermite interpolant: the same function to
round-off, derivatives included. Outside the knots a SimmSpline continues linearly with its end slope.
``MultiplierFunction`` (the scale a scaled model wraps the knee splines in) is folded into the values.

Muscles: the muscles that cross the knee (``knee_angle_r``, else ``knee_angle_l``) are fitted at import into the
representation hexo's knee study uses (:mod:`hexo_drake.muscles.opensim_fit`: length and moment-arm polynomials of
knee and hip flexion evaluated with OpenSim, F0, l_opt, l_ts, pennation, v_max), stored as ``knee_muscles`` in the
same layout as ``hexo_drake/data/gait2392_knee_muscles.json``, and read by
:func:`hexo_drake.muscles.geometry.knee_muscles` (``model=``): a user's scaled model gives its own muscles.

Supported (anything else is one error naming it): joints ``WeldJoint``, ``PinJoint``, ``SliderJoint``,
``PlanarJoint``, ``CustomJoint``; axis functions ``Constant``, ``LinearFunction``, ``SimmSpline``,
``NaturalCubicSpline`` and ``MultiplierFunction`` of those, each a function of at most one coordinate;
rotational and translational coordinates (not OpenSim's "coupled" motion type); no enabled constraints;
forces only muscles and actuators (inverse dynamics excludes muscles, as OpenSim's ID setup does, and an
actuator at zero control applies nothing).
"""

import dataclasses
import datetime
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import MultibodyForces

from hexo_drake.errors import HexoInputError

FORMAT = "hexo-opensim-model/1"
IMPORTER = 2
"""Version of what an import holds (2: the knee muscles); a cached import of another version is imported again."""
SUPPORTED_JOINTS = ("WeldJoint", "PinJoint", "SliderJoint", "PlanarJoint", "CustomJoint")
SUPPORTED_FUNCTIONS = ("Constant", "LinearFunction", "SimmSpline", "NaturalCubicSpline", "MultiplierFunction")
DATA_DIR = Path(__file__).resolve().parents[1] / "data"
SHIPPED_MODELS = {"subject01": DATA_DIR / "opensim_subject01.json",
                  "gait2392_knee_seated": DATA_DIR / "opensim_gait2392_knee_seated.json"}
"""Named imported models shipped with the package (``scripts/import_opensim_model.py`` derives them)."""
LICENCE = "CC BY 3.0"


# ---------------------------------------------------------------------------------------------------------
# Axis functions: s = f(q), vectorised, with f' and f''
# ---------------------------------------------------------------------------------------------------------

def function_value(function: dict, q: np.ndarray, order: int = 0) -> np.ndarray:
    """f(q) (``order`` 0), f'(q) (1) or f''(q) (2) of a stored axis function (module doc)."""
    q = np.asarray(q, float)
    kind = function["type"]
    if kind == "constant":
        return np.full_like(q, function["value"] if order == 0 else 0.0)
    if kind == "linear":
        return (function["slope"] * q + function["intercept"] if order == 0 else
                np.full_like(q, function["slope"] if order == 1 else 0.0))
    if kind != "hermite":
        raise HexoInputError(f"axis function type {kind!r} is not one of constant, linear, hermite")
    x, y, m = (np.asarray(function[k], float) for k in ("x", "y", "dydx"))
    i = np.clip(np.searchsorted(x, q, side="right") - 1, 0, len(x) - 2)
    h = x[i + 1] - x[i]
    t = (q - x[i]) / h
    y0, y1, m0, m1 = y[i], y[i + 1], m[i] * h, m[i + 1] * h
    if order == 0:
        inside = ((2 * t**3 - 3 * t**2 + 1) * y0 + (t**3 - 2 * t**2 + t) * m0 + (-2 * t**3 + 3 * t**2) * y1
                  + (t**3 - t**2) * m1)
        below, above = y[0] + m[0] * (q - x[0]), y[-1] + m[-1] * (q - x[-1])
    elif order == 1:
        inside = ((6 * t**2 - 6 * t) * y0 + (3 * t**2 - 4 * t + 1) * m0 + (-6 * t**2 + 6 * t) * y1
                  + (3 * t**2 - 2 * t) * m1) / h
        below, above = np.full_like(q, m[0]), np.full_like(q, m[-1])
    else:
        inside = ((12 * t - 6) * y0 + (6 * t - 4) * m0 + (-12 * t + 6) * y1 + (6 * t - 2) * m1) / h**2
        below = above = np.zeros_like(q)
    return np.where(q < x[0], below, np.where(q > x[-1], above, inside))


# ---------------------------------------------------------------------------------------------------------
# The description (JSON) and its URDF
# ---------------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ModelDescription:
    """An imported OpenSim model (module doc), the content of the cached JSON."""

    data: dict

    @property
    def name(self) -> str:
        return self.data["name"]

    @property
    def coordinates(self) -> tuple[str, ...]:
        return tuple(self.data["coordinate_order"])

    def save(self, path: Path, urdf_path: Path | None = None) -> None:
        """Write the JSON (``path``) and the URDF (default: beside it, same stem), each whole or not at all."""
        from hexo_drake.io.results import write_text

        path = Path(path)
        write_text(path, json.dumps(self.data, indent=1) + "\n")
        write_text(Path(urdf_path) if urdf_path is not None else path.with_suffix(".urdf"), self.urdf())

    @staticmethod
    def load(path: Path) -> "ModelDescription":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as error:
            raise HexoInputError(f"{path}: cannot read ({error.strerror or error})") from None
        except json.JSONDecodeError as error:
            raise HexoInputError(f"{path}: not a JSON file ({error.msg}, line {error.lineno})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise HexoInputError(f"{path}: not an imported OpenSim model (expected format {FORMAT!r}); "
                                 "import the .osim with `--model MODEL.osim` (the opensim extra)")
        return ModelDescription(data)

    def chain(self) -> list[dict]:
        """The Drake joints of the model in tree order: each {name, type (revolute|prismatic|fixed), parent,
        child, X (4×4: the joint frame in the parent link), axis, coordinate, function} (module doc)."""
        out = []
        for joint in self.data["joints"]:
            parent = "world" if joint["parent"] == "ground" else joint["parent"]
            pending = _transform(joint["parent_offset"])
            variable = [a for a in joint["axes"] if a["function"]["type"] != "constant"]
            if not variable:
                pending = pending @ _constant_axes(joint["axes"]) @ np.linalg.inv(_transform(joint["child_offset"]))
                out.append(dict(name=joint["name"], type="fixed", parent=parent, child=joint["child"],
                                X=pending, axis=None, coordinate=None, function=None))
                continue
            link = parent
            for k, axis in enumerate(joint["axes"]):
                f = axis["function"]
                if f["type"] == "constant":
                    pending = pending @ _axis_transform(axis["kind"], axis["axis"], f["value"])
                    continue
                child = f"{joint['name']}__{axis['name']}"
                out.append(dict(name=child, type="revolute" if axis["kind"] == "rotation" else "prismatic",
                                parent=link, child=child, X=pending, axis=np.asarray(axis["axis"], float),
                                coordinate=axis["coordinate"], function=f))
                link, pending = child, np.eye(4)
            out.append(dict(name=f"{joint['name']}__child", type="fixed", parent=link, child=joint["child"],
                            X=pending @ np.linalg.inv(_transform(joint["child_offset"])), axis=None,
                            coordinate=None, function=None))
        return out

    def urdf(self) -> str:
        """URDF text of the model (OpenSim's ground frame as the world; module doc)."""
        links = []
        for name, body in self.data["bodies"].items():
            i = np.asarray(body["inertia_kg_m2"], float)
            com = body["com_m"]
            links.append(f'  <link name="{name}"><inertial><origin xyz="{com[0]:.12g} {com[1]:.12g} {com[2]:.12g}"/>'
                         f'<mass value="{body["mass_kg"]:.12g}"/><inertia ixx="{i[0]:.12g}" iyy="{i[1]:.12g}" '
                         f'izz="{i[2]:.12g}" ixy="{i[3]:.12g}" ixz="{i[4]:.12g}" iyz="{i[5]:.12g}"/></inertial></link>')
        joints = []
        for j in self.chain():
            X = RigidTransform(j["X"])
            xyz, rpy = X.translation(), RollPitchYaw(X.rotation()).vector()
            origin = (f'<origin xyz="{xyz[0]:.12g} {xyz[1]:.12g} {xyz[2]:.12g}" '
                      f'rpy="{rpy[0]:.12g} {rpy[1]:.12g} {rpy[2]:.12g}"/>')
            if j["type"] != "fixed":
                links.append(f'  <link name="{j["child"]}"/>')
                a = j["axis"]
                kind = "continuous" if j["type"] == "revolute" else "prismatic"
                limit = '' if kind == "continuous" else '<limit lower="-10" upper="10" effort="0" velocity="0"/>'
                joints.append(f'  <joint name="{j["name"]}" type="{kind}"><parent link="{j["parent"]}"/>'
                              f'<child link="{j["child"]}"/>{origin}<axis xyz="{a[0]:.12g} {a[1]:.12g} {a[2]:.12g}"/>'
                              f'{limit}</joint>')
            else:
                joints.append(f'  <joint name="{j["name"]}" type="fixed"><parent link="{j["parent"]}"/>'
                              f'<child link="{j["child"]}"/>{origin}</joint>')
        source = self.data["source"]
        return (f'<?xml version="1.0"?>\n<!-- {self.name}: imported from {source["file"]} ({source["licence"]}; '
                f'{source["credits"][:200]}...) by {self.data["generator"]}. Frames: OpenSim ground (x forward, '
                f'y up, z right). Coupled axes (spline functions of the coordinates) are separate joints here; '
                f'their coupling is in the JSON of the same name (hexo_drake.models.opensim_import). -->\n'
                f'<robot name="{self.name}">\n' + "\n".join(links + joints) + "\n</robot>\n")


def _rotation_xyz_body_fixed(angles) -> np.ndarray:
    """OpenSim's PhysicalOffsetFrame ``orientation``: x-y-z body-fixed Euler angles."""
    R = np.eye(3)
    for axis, angle in zip(np.eye(3), angles):
        R = R @ RotationMatrix(_axis_angle(axis, angle)).matrix()
    return R


def _axis_angle(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _transform(offset: dict) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = _rotation_xyz_body_fixed(offset["orientation_rad"])
    X[:3, 3] = offset["translation_m"]
    return X


def _axis_transform(kind: str, axis, value: float) -> np.ndarray:
    X = np.eye(4)
    if kind == "rotation":
        X[:3, :3] = _axis_angle(axis, value)
    else:
        X[:3, 3] = np.asarray(axis, float) / np.linalg.norm(axis) * value
    return X


def _constant_axes(axes) -> np.ndarray:
    X = np.eye(4)
    for a in axes:
        X = X @ _axis_transform(a["kind"], a["axis"], a["function"]["value"])
    return X


# ---------------------------------------------------------------------------------------------------------
# The plant and inverse dynamics
# ---------------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class AppliedLoad:
    """A known external load on a body, everything in the ground frame, one row per frame: force (N) applied
    at a point (m), plus a free torque (N·m) — an OpenSim ``ExternalForce`` expressed in ground."""

    body: str
    force_N: np.ndarray
    point_m: np.ndarray
    torque_Nm: np.ndarray


class OpensimModel:
    """The Drake plant of an imported model and its coupled inverse dynamics (module doc)."""

    def __init__(self, description: ModelDescription):
        from hexo_drake.models.seated_knee import make_parser

        self.description = description
        self.coordinates = description.coordinates
        plant = MultibodyPlant(0.0)
        make_parser(plant).AddModelsFromString(description.urdf(), "urdf")
        plant.mutable_gravity_field().set_gravity_vector(description.data["gravity_m_s2"])
        plant.Finalize()
        self.plant = plant
        index = {c: i for i, c in enumerate(self.coordinates)}
        self._map = []  # (position index, velocity index, coordinate index, function) per chain joint
        for j in description.chain():
            if j["type"] == "fixed":
                continue
            joint = plant.GetJointByName(j["name"])
            self._map.append((joint.position_start(), joint.velocity_start(), index[j["coordinate"]], j["function"]))
        if len(self._map) != plant.num_velocities():
            raise RuntimeError("imported model: chain joints and plant velocities disagree")
        self._context = plant.CreateDefaultContext()
        self._forces = MultibodyForces(plant)

    @property
    def coordinate_kinds(self) -> dict[str, str]:
        """``rotational`` or ``translational`` for each coordinate."""
        return {c: self.description.data["coordinates"][c]["motion"] for c in self.coordinates}

    def chain_state(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray):
        """Plant positions, velocities, accelerations (frames × n) and the coupling Jacobian's non-zeros
        f'(q) (frames × chain joints) of coordinates q, q̇, q̈ (frames × coordinates, OpenSim order)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(a, float)) for a in (q, qd, qdd))
        n = self.plant.num_velocities()
        s, sd, sdd, jac = (np.empty((q.shape[0], n)) for _ in range(4))
        for k, (p, v, c, f) in enumerate(self._map):
            d1 = function_value(f, q[:, c], 1)
            s[:, p] = function_value(f, q[:, c], 0)
            sd[:, v] = d1 * qd[:, c]
            sdd[:, v] = d1 * qdd[:, c] + function_value(f, q[:, c], 2) * qd[:, c] ** 2
            jac[:, k] = d1
        return s, sd, sdd, jac

    def inverse_dynamics(self, q, qd, qdd, loads: tuple[AppliedLoad, ...] = ()) -> np.ndarray:
        """Generalized forces (frames × coordinates, OpenSim's signs and units) that produce q̈ at (q, q̇)
        under gravity and the known ``loads``: τ_q = Jᵀ τ_chain (module doc)."""
        plant, context, forces = self.plant, self._context, self._forces
        s, sd, sdd, jac = self.chain_state(q, qd, qdd)
        frames = s.shape[0]
        bodies = [(plant.GetBodyByName(load.body), load) for load in loads]
        tau_chain = np.empty_like(sd)
        for k in range(frames):
            plant.SetPositions(context, s[k])
            plant.SetVelocities(context, sd[k])
            plant.CalcForceElementsContribution(context, forces)
            for body, load in bodies:
                p_WBo = body.EvalPoseInWorld(context).translation()
                body.AddInForce(context, load.point_m[k] - p_WBo, SpatialForce(load.torque_Nm[k], load.force_N[k]),
                                plant.world_frame(), forces)
            tau_chain[k] = plant.CalcInverseDynamics(context, sdd[k], forces)
        tau = np.zeros((frames, len(self.coordinates)))
        for k, (_, v, c, _) in enumerate(self._map):
            tau[:, c] += jac[:, k] * tau_chain[:, v]
        return tau

    def body_poses(self, q: np.ndarray) -> dict[str, RigidTransform]:
        """Pose in ground of every body at coordinates ``q`` (one frame)."""
        s, _, _, _ = self.chain_state(np.atleast_2d(q), np.zeros((1, len(q))), np.zeros((1, len(q))))
        self.plant.SetPositions(self._context, s[0])
        return {name: self.plant.GetBodyByName(name).EvalPoseInWorld(self._context)
                for name in self.description.data["bodies"]}


# ---------------------------------------------------------------------------------------------------------
# Resolving --model, and the import itself (needs the opensim extra)
# ---------------------------------------------------------------------------------------------------------

def cache_dir() -> Path:
    """Where imports of user models are cached: ``$HEXO_CACHE_DIR`` or ``$XDG_CACHE_HOME/hexo-drake/opensim``
    (default ``~/.cache/hexo-drake/opensim``)."""
    if os.environ.get("HEXO_CACHE_DIR"):
        return Path(os.environ["HEXO_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hexo-drake" / "opensim"


def model_version(model: str | Path) -> tuple[int, int] | None:
    """(mtime, size) of the file behind ``model`` (as :func:`load_model` takes it), a key for caches of what is
    derived from it; None if there is no such file (:func:`load_model` then reports it)."""
    try:
        stat = os.stat(SHIPPED_MODELS.get(str(model), Path(model)))
    except OSError:
        return None
    return stat.st_mtime_ns, stat.st_size


def load_model(model: str | Path) -> OpensimModel:
    """An :class:`OpensimModel` of :func:`load_description`."""
    return OpensimModel(load_description(model))


def load_description(model: str | Path) -> ModelDescription:
    """The :class:`ModelDescription` of a shipped name (:data:`SHIPPED_MODELS`), a cached import (``.json``) or an
    ``.osim`` file (imported once with the ``opensim`` extra, then read from :func:`cache_dir`, keyed by the
    file's SHA-256, so the import runs once per model file)."""
    key = str(model)
    if key in SHIPPED_MODELS:
        return ModelDescription.load(SHIPPED_MODELS[key])
    path = Path(key)
    if path.suffix.lower() == ".json":
        return ModelDescription.load(path)
    if path.suffix.lower() != ".osim":
        raise HexoInputError(f"--model {key}: expected an OpenSim .osim file, an imported model .json or one "
                             f"of {sorted(SHIPPED_MODELS)}")
    if not path.is_file():
        raise HexoInputError(f"{path}: no such file")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    cached = cache_dir() / f"{path.stem}-{digest}.json"
    if cached.is_file():
        description = ModelDescription.load(cached)
        if description.data.get("importer") == IMPORTER:
            return description
    description = import_osim(path)
    cached.parent.mkdir(parents=True, exist_ok=True)
    description.save(cached)
    return description


def _opensim():
    try:
        import opensim
    except ImportError:
        raise HexoInputError("importing an .osim model needs the opensim extra (pip install 'hexo-drake[opensim]'); "
                             "or pass an imported model's .json") from None
    return opensim


def _vec(v) -> list[float]:
    return [float(v.get(i)) for i in range(3)]


def _function(opensim, function, where: str) -> dict:
    kind = function.getConcreteClassName()
    if kind == "Constant":
        return {"type": "constant", "value": float(opensim.Constant.safeDownCast(function).getValue())}
    if kind == "LinearFunction":
        f = opensim.LinearFunction.safeDownCast(function)
        return {"type": "linear", "slope": float(f.getSlope()), "intercept": float(f.getIntercept())}
    scale, inner = 1.0, function
    if kind == "MultiplierFunction":
        f = opensim.MultiplierFunction.safeDownCast(function)
        scale, inner = float(f.getScale()), f.getFunction()
        kind = inner.getConcreteClassName()
        if kind in ("Constant", "LinearFunction"):
            g = _function(opensim, inner, where)
            return ({"type": "constant", "value": scale * g["value"]} if kind == "Constant" else
                    {"type": "linear", "slope": scale * g["slope"], "intercept": scale * g["intercept"]})
    if kind not in ("SimmSpline", "NaturalCubicSpline"):
        raise HexoInputError(f"{where}: function type {kind} is not supported (supported: "
                             f"{', '.join(SUPPORTED_FUNCTIONS)})")
    spline = getattr(opensim, kind).safeDownCast(inner)
    x = [float(spline.getX(i)) for i in range(spline.getSize())]
    order = opensim.StdVectorInt()
    order.append(0)
    y = [scale * float(inner.calcValue(opensim.Vector(1, xi))) for xi in x]
    dydx = [scale * float(inner.calcDerivative(order, opensim.Vector(1, xi))) for xi in x]
    return {"type": "hermite", "x": x, "y": y, "dydx": dydx, "opensim_type": kind, "scale": scale}


def _offset(frame) -> dict:
    T = frame.findTransformInBaseFrame()
    R = T.R()
    matrix = np.array([[R.get(i, k) for k in range(3)] for i in range(3)])
    # x-y-z body-fixed Euler angles of R (OpenSim's orientation convention)
    b = math.asin(max(-1.0, min(1.0, matrix[0, 2])))
    a = math.atan2(-matrix[1, 2], matrix[2, 2])
    c = math.atan2(-matrix[0, 1], matrix[0, 0])
    return {"translation_m": _vec(T.p()), "orientation_rad": [a, b, c]}


def _joint_axes(opensim, joint, kind: str) -> list[dict]:
    name = joint.getName()
    if kind == "WeldJoint":
        return []

    def coordinate(i):
        return joint.get_coordinates(i).getName()

    identity = {"type": "linear", "slope": 1.0, "intercept": 0.0}
    if kind == "PinJoint":
        return [{"name": "rotation1", "kind": "rotation", "axis": [0.0, 0.0, 1.0], "coordinate": coordinate(0),
                 "function": identity}]
    if kind == "SliderJoint":
        return [{"name": "translation1", "kind": "translation", "axis": [1.0, 0.0, 0.0], "coordinate": coordinate(0),
                 "function": identity}]
    if kind == "PlanarJoint":
        return [{"name": "translation1", "kind": "translation", "axis": [1.0, 0.0, 0.0], "coordinate": coordinate(1),
                 "function": identity},
                {"name": "translation2", "kind": "translation", "axis": [0.0, 1.0, 0.0], "coordinate": coordinate(2),
                 "function": identity},
                {"name": "rotation1", "kind": "rotation", "axis": [0.0, 0.0, 1.0], "coordinate": coordinate(0),
                 "function": identity}]
    transform = opensim.CustomJoint.safeDownCast(joint).getSpatialTransform()
    axes = []
    for i in (3, 4, 5, 0, 1, 2):  # translations (in the parent frame) first, then the rotations
        axis = transform.getTransformAxis(i)
        names = axis.getCoordinateNamesInArray()
        where = f"joint {name} {axis.getName()}"
        if names.getSize() > 1:
            raise HexoInputError(f"{where}: a function of {names.getSize()} coordinates is not supported (one at most)")
        function = _function(opensim, axis.getFunction(), where)
        if names.getSize() == 0 and function["type"] != "constant":
            function = {"type": "constant", "value": float(axis.getFunction().calcValue(opensim.Vector(1, 0.0)))}
        axes.append({"name": axis.getName(), "kind": "rotation" if i < 3 else "translation",
                     "axis": _vec(axis.getAxis()), "coordinate": names.get(0) if names.getSize() else None,
                     "function": function})
    return axes


def import_osim(path: Path, verify: bool = True) -> ModelDescription:
    """Read ``path`` with OpenSim's API into a :class:`ModelDescription` (module doc); ``verify`` checks it
    against OpenSim (:func:`verify_against_opensim`)."""
    opensim = _opensim()
    path = Path(path)
    if not path.is_file():
        raise HexoInputError(f"{path}: no such file")
    try:
        model = opensim.Model(str(path))
        model.finalizeFromProperties()
        model.finalizeConnections()
    except Exception as error:  # OpenSim raises its own exception types
        raise HexoInputError(f"{path}: OpenSim cannot read it ({str(error).splitlines()[0]})") from None
    where = str(path)
    for constraint in model.getConstraintSet():
        if constraint.get_isEnforced():
            raise HexoInputError(f"{where}: constraint {constraint.getName()} ({constraint.getConcreteClassName()}) "
                                 "is not supported (a gait2392-family model has none)")
    for force in model.getForceSet():
        if opensim.Muscle.safeDownCast(force) is None and opensim.Actuator.safeDownCast(force) is None \
                and force.get_appliesForce():
            raise HexoInputError(f"{where}: force {force.getName()} ({force.getConcreteClassName()}) is not "
                                 "supported: only muscles and actuators (excluded from inverse dynamics)")
    bodies = {}
    for body in model.getBodySet():
        inertia = body.getInertia()
        bodies[body.getName()] = {"mass_kg": float(body.getMass()), "com_m": _vec(body.getMassCenter()),
                                  "inertia_kg_m2": _vec(inertia.getMoments()) + _vec(inertia.getProducts())}
    coordinates = {}
    for c in model.getCoordinateSet():
        motion = {1: "rotational", 2: "translational"}.get(int(c.getMotionType()))
        if motion is None:
            raise HexoInputError(f"{where}: coordinate {c.getName()} has OpenSim's coupled motion type; not supported")
        coordinates[c.getName()] = {"joint": c.getJoint().getName(), "motion": motion,
                                    "default": float(c.getDefaultValue()),
                                    "range": [float(c.getRangeMin()), float(c.getRangeMax())],
                                    "locked": bool(c.get_locked())}
    for joint in model.getJointSet():
        if joint.getConcreteClassName() not in SUPPORTED_JOINTS:
            raise HexoInputError(f"{where}: joint {joint.getName()} is a {joint.getConcreteClassName()}; not "
                                 f"supported (supported: {', '.join(SUPPORTED_JOINTS)})")
    joints, placed = [], {"ground"}
    pending = list(model.getJointSet())
    while pending:  # tree order: a joint after the joint of its parent body
        ready = [j for j in pending if j.getParentFrame().findBaseFrame().getName() in placed]
        if not ready:
            names = ", ".join(j.getName() for j in pending)
            raise HexoInputError(f"{where}: joints {names} do not connect to ground (a closed or detached chain)")
        for joint in ready:
            kind = joint.getConcreteClassName()
            parent, child = joint.getParentFrame(), joint.getChildFrame()
            joints.append({"name": joint.getName(), "type": kind, "parent": parent.findBaseFrame().getName(),
                           "child": child.findBaseFrame().getName(), "parent_offset": _offset(parent),
                           "child_offset": _offset(child), "axes": _joint_axes(opensim, joint, kind)})
            placed.add(child.findBaseFrame().getName())
            pending.remove(joint)
    missing = set(bodies) - placed
    if missing:
        raise HexoInputError(f"{where}: bodies {sorted(missing)} are not reached by any joint from ground")
    order = list(coordinates)  # the CoordinateSet's order (a motion file's usual column order)
    unused = set(coordinates) - {a["coordinate"] for j in joints for a in j["axes"] if a["coordinate"]}
    if unused:
        raise HexoInputError(f"{where}: coordinates {sorted(unused)} drive no transform axis; not supported")
    credits = model.get_credits() if hasattr(model, "get_credits") else ""
    data = {
        "format": FORMAT,
        "name": path.stem,
        "source": {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                   "opensim_model_name": model.getName(), "licence": _licence(credits), "credits": credits},
        "generator": f"hexo_drake.models.opensim_import.import_osim with opensim {opensim.__version__}",
        "opensim_version": opensim.__version__,
        "date": datetime.date.today().isoformat(),
        "frames": "OpenSim ground and body frames: x forward, y up, z right; SI units; OpenSim's signs",
        "gravity_m_s2": _vec(model.getGravity()),
        "bodies": bodies,
        "joints": joints,
        "coordinates": coordinates,
        "coordinate_order": order,
        "importer": IMPORTER,
    }
    from hexo_drake.muscles.opensim_fit import model_knee_muscles

    try:
        muscles = model_knee_muscles(opensim, model, where)
    except HexoInputError:
        raise
    except Exception as error:  # OpenSim raises its own exception types
        raise HexoInputError(f"{where}: OpenSim cannot evaluate its knee muscles ({str(error).splitlines()[0]})") from None
    if muscles is not None:
        data["knee_muscles"] = muscles
    description = ModelDescription(data)
    if verify:
        data["verification"] = verify_against_opensim(description, path)
    return description


def _licence(credits: str) -> str:
    """CC BY 3.0 when the model's ``<credits>`` say so (the gait2392 family does), else a pointer to them."""
    return LICENCE if "CCBY3.0" in credits.replace(" ", "") or "licenses/by/3.0" in credits else "see the credits"


def verify_against_opensim(description: ModelDescription, path: Path, samples: int = 6, seed: int = 0) -> dict:
    """Compare the imported plant with OpenSim at ``samples`` random states within the coordinate ranges: each
    body's pose in ground, and the generalized forces of OpenSim's InverseDynamicsSolver (all forces removed,
    gravity only). Returns the largest differences; raises HexoInputError naming the worst body or coordinate
    if a pose differs by more than 1 µm / 1 µrad or a generalized force by more than 1e-6 of its scale."""
    opensim = _opensim()
    model = opensim.Model(str(path))
    forces = model.updForceSet()
    for i in reversed(range(forces.getSize())):
        forces.remove(i)
    state = model.initSystem()
    solver = opensim.InverseDynamicsSolver(model)
    ours = OpensimModel(description)
    rng = np.random.default_rng(seed)
    names = ours.coordinates
    set_ = model.getCoordinateSet()
    worst_pose, worst_tau = (0.0, ""), (0.0, "")
    index = _u_indices(opensim, model, state)
    for _ in range(samples):
        q = np.array([rng.uniform(*description.data["coordinates"][c]["range"]) for c in names])
        q = np.clip(q, -3.0, 3.0)
        qd, qdd = rng.normal(0, 2.0, len(names)), rng.normal(0, 10.0, len(names))
        for i, c in enumerate(names):
            set_.get(c).setValue(state, q[i], False)
            set_.get(c).setSpeedValue(state, qd[i])
        model.realizeAcceleration(state)
        poses = ours.body_poses(q)
        for body in model.getBodySet():
            p = _vec(body.getPositionInGround(state))
            R = body.getTransformInGround(state).R()
            R = np.array([[R.get(i, k) for k in range(3)] for i in range(3)])
            X = poses[body.getName()]
            err = max(np.abs(X.translation() - p).max(), np.abs(X.rotation().matrix() - R).max())
            if err > worst_pose[0]:
                worst_pose = (float(err), body.getName())
        # OpenSim's u order is the multibody tree order; map udot by coordinate through the state's names
        udot = opensim.Vector(state.getNU(), 0.0)
        for i, c in enumerate(names):
            udot.set(index[c], qdd[i])
        tau_os = solver.solve(state, udot)
        reference = np.array([tau_os.get(index[c]) for c in names])
        mine = ours.inverse_dynamics(q[None], qd[None], qdd[None])[0]
        scale = max(1.0, np.abs(reference).max())
        k = int(np.argmax(np.abs(mine - reference)))
        if abs(mine[k] - reference[k]) / scale > worst_tau[0]:
            worst_tau = (float(abs(mine[k] - reference[k]) / scale), names[k])
    if worst_pose[0] > 1e-6:
        raise HexoInputError(f"{path}: the imported kinematics of body {worst_pose[1]} differ from OpenSim's by "
                             f"{worst_pose[0]:.3g} (m or rotation-matrix entry): its joint is not reproduced")
    if worst_tau[0] > 1e-6:
        raise HexoInputError(f"{path}: the imported inverse dynamics of {worst_tau[1]} differ from OpenSim's by "
                             f"{worst_tau[0]:.3g} of the generalized-force scale: its joint is not reproduced")
    return {"samples": samples, "max_pose_error": worst_pose[0], "max_generalized_force_relative_error": worst_tau[0]}


def _u_indices(opensim, model, state) -> dict[str, int]:
    """Coordinate name → index in OpenSim's u (speed) vector."""
    out = {}
    for c in model.getCoordinateSet():
        state.setU(opensim.Vector(state.getNU(), 0.0))
        c.setSpeedValue(state, 1.0)
        values = state.getU()
        out[c.getName()] = int(np.argmax([abs(values.get(i)) for i in range(state.getNU())]))
    state.setU(opensim.Vector(state.getNU(), 0.0))
    return out
