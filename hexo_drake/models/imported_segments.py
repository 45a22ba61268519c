"""The whole-body human's segments from an imported OpenSim model (:mod:`hexo_drake.models.opensim_import`),
the alternative to :func:`hexo_drake.models.anthropometry.subject_segments`: same :class:`Segment` structure,
taken from the model's own bodies instead of gait2392 or de Leva scaled to a mass and a height.

Supported: gait2392-family models (gait2392, gait2354, gait10dof18musc and their scaled subjects), i.e. the
OpenSim body names ``pelvis``, ``femur_r/l``, ``tibia_r/l``, ``talus_r/l``, ``calcn_r/l``, ``toes_r/l``. Shipped:
``subject01`` (``hexo_drake/data/opensim_subject01.json``: OpenSim's planar gait10dof18musc scaled to
subject01, opensim-models ``Pipelines/Gait10dof18musc/OutputReference/subject01.osim``, 72.6 kg; model by
A. Seth after Delp et al. 1990 (IEEE TBME 37:757-767), Yamaguchi & Zajac 1989 (J Biomech 22:1-10) and
Anderson & Pandy 1999/2001; licence CC BY 3.0, as the JSON's ``source`` records).

Mapping (bodies by the kinematic tree, so a model's extra bodies fall where they hang):

- ``hat`` (head-arms-trunk, the whole-body ``pelvis`` link): every body outside the legs — pelvis and torso,
  plus head and arms where a model has them (gait2392 lumps them into ``torso``) — welded at the model's
  default pose (lumbar and any arm coordinates at their defaults);
- ``thigh``: the femur's subtree above the tibia (the femur; a patella where a model hangs one on it);
- ``shank``: the tibia's subtree above the talus;
- ``foot``: the talus's subtree (talus + calcaneus + toes: gait10dof18musc welds subtalar and MTP; a 3-D
  model's subtalar and MTP coordinates are taken at their defaults).

Each merged segment's mass is the sum, its COM the mass-weighted mean and its inertia about that COM the sum of
the bodies' central inertias rotated into the segment frame plus the parallel-axis terms m(|d|²E − d dᵀ).
Segment lengths are joint-centre distances at the default pose: the pelvis's ``distal_joint_m`` is the right
hip centre, the thigh's the knee centre, the shank's the ankle centre.

Frames, units, signs — stated once here: SI units; every segment in its OpenSim body frame (x anterior, y
up / proximal, z to the right) with its origin at its proximal joint centre (the HAT: the pelvis origin), at
the model's default pose, which must be the standing pose with every segment frame aligned at zero hip, knee
and ankle angles (OpenSim's convention for these models; the whole body's q = 0). Right-side values; the
left leg must be the right's mirror image (z → −z) to 1e-9, as the whole body mirrors it.

The knee: the model's tibia translates along cubic splines of ``knee_angle`` (OpenSim's CustomJoint, imported
as a chain of joints with massless links, for inverse dynamics). The whole-body knee is a fixed-axis pin at the
knee centre the splines give at the default knee angle (0, full extension, for subject01), fitted there. Over
0-90° of flexion the coupled knee's centre — the tibia origin in the femur frame, hence every point of the
shank, since the rotation is the same — departs from the pin's by up to
:attr:`ImportedHuman.knee_centre_deviation_m`, measured by :func:`knee_centre_deviation_m`: for subject01
22.7 mm, at 90° (8.9 mm anterior and 20.8 mm distal along the femur); 10.8 mm at 45°, 4.5 mm at 20°, 1.8 mm
at 10°, 0.8 mm at 5° — quiet standing keeps the knee within a few degrees of extension, where the pin is within
a millimetre or two of the coupled knee. The pin is the model's knee only near the default angle: for deep
flexion use the imported plant itself (:class:`~hexo_drake.models.opensim_import.OpensimModel`).

Landmarks the models do not carry (no contact geometry or foot markers): gait2392's, riding on the body they
belong to and scaled with it (:func:`hexo_drake.models.anthropometry.generic_foot_length_m` and
``hexo_drake.models.whole_body.subject_geometry`` for the built-in human): the heel is the calcaneus origin;
the sole lies gait2392's standing calcaneus-origin height above the floor (its standing ankle height minus the
talus-calcaneus drop, 16.1 mm) below the calcaneus origin; the toe tip is the toes origin plus a 5 cm phalanx;
the foot is 9 cm wide — those three lengths times the calcaneus's scale relative to gait2392 (its MTP offset's
length over gait2392's). For subject01 (calcaneus scale 1.027): ankle 63.3 mm above the sole, heel 54.3 mm behind
and toe tip 180.7 mm ahead of the ankle, 92.4 mm wide. (Standing the model at its default ``pelvis_ty``,
1.015 m, would put the ankle at 68.1 mm: a scaled model's default pelvis height is not a measured stance, so it
is not used.)
"""

import dataclasses
import functools

import numpy as np

from hexo_drake.errors import HexoInputError
from hexo_drake.models.anthropometry import GAIT2392_PELVIS_HEIGHT_M, Segment, gait2392_data, generic_foot_length_m
from hexo_drake.models.opensim_import import SHIPPED_MODELS, OpensimModel, load_model, model_version

PREFIX = "opensim:"
"""An anthropometry naming an imported model: ``opensim:<shipped name | model .json | .osim>``."""
SEGMENT_ROOTS = {"thigh": "femur", "shank": "tibia", "foot": "talus"}
KNEE_FLEXION_RANGE_RAD = (0.0, np.pi / 2)
"""The range over which :func:`knee_centre_deviation_m` measures the coupled knee against the pin."""
GENERIC_FOOT_WIDTH_M = 0.09
"""gait2392's assumed sole width (``hexo_drake.models.whole_body.subject_geometry``)."""
SYMMETRY_RTOL = 1e-9


@dataclasses.dataclass(frozen=True)
class ImportedHuman:
    """An imported model mapped onto the whole-body human's segments (module doc: frames, units, mapping)."""

    name: str
    source: dict
    """The model's provenance (file, SHA-256, licence, credits) as its JSON records it."""
    total_mass_kg: float
    segments: dict[str, Segment]
    """``hat`` (pelvis frame, ``distal_joint_m`` the right hip centre), ``thigh``, ``shank``, ``foot`` (right)."""
    bodies: dict[str, tuple[str, ...]]
    """The model's bodies merged into each segment (right side for the legs)."""
    heel_x_m: float
    toe_x_m: float
    ankle_height_m: float
    foot_width_m: float
    """Foot landmarks in the ankle (talus) frame, x anterior; ankle height above the sole (module doc)."""
    pelvis_scale: float
    """The right hip centre's distance from the pelvis origin over gait2392's: scales ASSUMED pelvis-fixed
    positions (the exoskeleton's belt cuff) as the height ratio does for the built-in human."""
    knee_angle_rad: float
    """The default knee angle (OpenSim's ``knee_angle``, negative in flexion) at which the pin sits."""
    knee_centre_deviation_m: float
    """Largest distance of the coupled knee's centre from the pin's over 0-90° of flexion (module doc)."""


def is_imported(anthropometry: str) -> bool:
    return isinstance(anthropometry, str) and anthropometry.startswith(PREFIX)


def imported_human(anthropometry: str) -> ImportedHuman:
    """The mapped model of ``opensim:<model>`` (``<model>`` as :func:`~hexo_drake.models.opensim_import.load_model`
    takes it), cached per model file version."""
    if not is_imported(anthropometry) or len(anthropometry) == len(PREFIX):
        raise HexoInputError(f"anthropometry {anthropometry!r}: an imported model is named '{PREFIX}<model>', "
                             f"<model> one of {sorted(SHIPPED_MODELS)}, an imported model's .json or an .osim")
    model = anthropometry[len(PREFIX):]
    return _cached(model, model_version(model))


@functools.lru_cache(maxsize=8)
def _cached(model: str, version) -> ImportedHuman:
    return map_model(load_model(model))


def _children(data: dict) -> dict[str, list[str]]:
    out = {}
    for joint in data["joints"]:
        out.setdefault(joint["parent"], []).append(joint["child"])
    return out


def _subtree(children: dict, root: str) -> set[str]:
    out, stack = set(), [root]
    while stack:
        body = stack.pop()
        out.add(body)
        stack.extend(children.get(body, []))
    return out


def _merge(name: str, members, poses: dict, frame: str, bodies: dict, distal: str | None) -> Segment:
    """Bodies ``members`` rigidly merged, expressed in body ``frame`` (parallel-axis theorem, module doc)."""
    X_GF = poses[frame]
    masses, coms, inertias = [], [], []
    for body in sorted(members):
        X_FB = X_GF.inverse() @ poses[body]
        R = X_FB.rotation().matrix()
        b = bodies[body]
        xx, yy, zz, xy, xz, yz = b["inertia_kg_m2"]
        I_B = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        masses.append(b["mass_kg"])
        coms.append(X_FB @ np.asarray(b["com_m"], float))
        inertias.append(R @ I_B @ R.T)
    m = np.array(masses)
    total = float(m.sum())
    if not total > 0:
        raise HexoInputError(f"imported model: segment {name} ({', '.join(sorted(members))}) has no mass")
    com = (m[:, None] * np.array(coms)).sum(axis=0) / total
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in zip(m, coms, inertias):
        d = ci - com
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    distal_joint = None if distal is None else (X_GF.inverse() @ poses[distal]).translation()
    return Segment(name, total, com, inertia, distal_joint)


def _mirror(segment: Segment) -> Segment:
    S = np.diag([1.0, 1.0, -1.0])
    return Segment(segment.name, segment.mass_kg, S @ segment.com_m, S @ segment.inertia_about_com_kg_m2 @ S,
                   None if segment.distal_joint_m is None else S @ segment.distal_joint_m)


def _same(a: Segment, b: Segment) -> bool:
    pairs = [(a.mass_kg, b.mass_kg), (a.com_m, b.com_m), (a.inertia_about_com_kg_m2, b.inertia_about_com_kg_m2)]
    if a.distal_joint_m is not None:
        pairs.append((a.distal_joint_m, b.distal_joint_m))
    return all(np.allclose(x, y, rtol=SYMMETRY_RTOL, atol=1e-12) for x, y in pairs)


def _knee_joint(data: dict, side: str) -> tuple[dict, str]:
    joint = next(j for j in data["joints"] if j["child"] == f"tibia_{side}")
    rotations = [a for a in joint["axes"] if a["kind"] == "rotation" and a["coordinate"]]
    if len(rotations) != 1:
        raise HexoInputError(f"imported model: knee joint {joint['name']} must have one rotational coordinate, has "
                             f"{[a['coordinate'] for a in rotations]}")
    return joint, rotations[0]["coordinate"]


def knee_centre_deviation_m(model: OpensimModel, side: str = "r", samples: int = 181) -> float:
    """Largest distance, over 0-90° of knee flexion (``samples`` angles, OpenSim's ``knee_angle`` = −flexion),
    between the coupled knee's centre (the tibia origin in the femur frame) and its position at the default knee
    angle, the rest of the model at its defaults."""
    data = model.description.data
    _, coordinate = _knee_joint(data, side)
    q = np.array([data["coordinates"][c]["default"] for c in model.coordinates])
    k = model.coordinates.index(coordinate)

    def centre(angle):
        q[k] = angle
        poses = model.body_poses(q)
        return (poses[f"femur_{side}"].inverse() @ poses[f"tibia_{side}"]).translation()

    reference = centre(data["coordinates"][coordinate]["default"])
    lo, hi = KNEE_FLEXION_RANGE_RAD
    return float(max(np.linalg.norm(centre(-flexion) - reference) for flexion in np.linspace(lo, hi, samples)))


def map_model(model: OpensimModel) -> ImportedHuman:
    """The imported ``model`` mapped onto hat, thigh, shank, foot (module doc)."""
    description = model.description
    data = description.data
    bodies = data["bodies"]
    required = ["pelvis"] + [f"{b}_{s}" for s in ("r", "l") for b in ("femur", "tibia", "talus", "calcn", "toes")]
    missing = [b for b in required if b not in bodies]
    if missing:
        raise HexoInputError(f"imported model {description.name}: bodies {missing} missing; the whole-body human "
                             "needs a gait2392-family model (pelvis, femur, tibia, talus, calcn, toes on each side)")
    joints = {j["child"]: j for j in data["joints"]}
    for side in ("r", "l"):
        for body in ("femur", "tibia", "talus"):
            offset = joints[f"{body}_{side}"]["child_offset"]
            if np.any(np.abs(offset["translation_m"]) > 1e-12) or np.any(np.abs(offset["orientation_rad"]) > 1e-12):
                raise HexoInputError(f"imported model {description.name}: joint {joints[f'{body}_{side}']['name']} "
                                     f"has a child offset; the whole-body human needs {body}_{side}'s origin at its "
                                     "proximal joint centre")
    q = np.array([data["coordinates"][c]["default"] for c in model.coordinates])
    poses = model.body_poses(q)
    children = _children(data)
    chain = [("pelvis", "femur"), ("femur", "tibia"), ("tibia", "talus")]
    for side in ("r", "l"):
        for parent, child in chain:
            a, b = (parent if parent == "pelvis" else f"{parent}_{side}"), f"{child}_{side}"
            R = (poses[a].inverse() @ poses[b]).rotation().matrix()
            if not np.allclose(R, np.eye(3), atol=1e-9):
                raise HexoInputError(f"imported model {description.name}: at its default pose {b}'s frame is not "
                                     f"aligned with {a}'s; the whole-body human's q = 0 is the standing pose with "
                                     "aligned segment frames (set the default hip, knee and ankle angles to 0)")

    legs, members = set(), {}
    for side in ("r", "l"):
        for key, root in SEGMENT_ROOTS.items():
            below = {"thigh": "tibia", "shank": "talus", "foot": None}[key]
            group = _subtree(children, f"{root}_{side}")
            if below is not None:
                group -= _subtree(children, f"{below}_{side}")
            members[key, side] = group
            legs |= group
    hat_members = set(bodies) - legs
    if "pelvis" not in hat_members or not _subtree(children, "pelvis") >= set(bodies):
        raise HexoInputError(f"imported model {description.name}: every body must hang from the pelvis")

    segments = {"hat": _merge("hat", hat_members, poses, "pelvis", bodies, "femur_r")}
    distal = {"thigh": "tibia", "shank": "talus", "foot": None}
    for key, root in SEGMENT_ROOTS.items():
        right, left = (_merge(key, members[key, s], poses, f"{root}_{s}", bodies,
                              None if distal[key] is None else f"{distal[key]}_{s}") for s in ("r", "l"))
        if not _same(right, _mirror(left)):
            raise HexoInputError(f"imported model {description.name}: the left {key} is not the right's mirror image; "
                                 "the whole-body human is symmetric")
        segments[key] = right
    hip_l = (poses["pelvis"].inverse() @ poses["femur_l"]).translation()
    if not np.allclose(hip_l, np.diag([1.0, 1.0, -1.0]) @ segments["hat"].distal_joint_m, rtol=SYMMETRY_RTOL,
                       atol=1e-12):
        raise HexoInputError(f"imported model {description.name}: the hip centres are not mirror images")

    generic = gait2392_data()["joint_child_origin_in_parent_m"]
    X_talus = poses["talus_r"].inverse()
    calcn, toes = ((X_talus @ poses[b]).translation() for b in ("calcn_r", "toes_r"))
    foot_scale = float(np.linalg.norm((poses["calcn_r"].inverse() @ poses["toes_r"]).translation())
                       / np.linalg.norm(generic["mtp_r"]))
    generic_sole_below_calcn = (GAIT2392_PELVIS_HEIGHT_M + generic["hip_r"][1] + generic["knee_r"][1]
                                + generic["ankle_r"][1] + generic["subtalar_r"][1])
    phalanx = generic_foot_length_m() - generic["subtalar_r"][0] - generic["mtp_r"][0]
    _, knee_coordinate = _knee_joint(data, "r")
    total = float(sum(b["mass_kg"] for b in bodies.values()))
    return ImportedHuman(
        name=description.name, source=dict(data.get("source", {})), total_mass_kg=total, segments=segments,
        bodies={"hat": tuple(sorted(hat_members)),
                **{key: tuple(sorted(members[key, "r"])) for key in SEGMENT_ROOTS}},
        heel_x_m=float(calcn[0]), toe_x_m=float(toes[0] + phalanx * foot_scale),
        ankle_height_m=float(-calcn[1] + generic_sole_below_calcn * foot_scale),
        foot_width_m=GENERIC_FOOT_WIDTH_M * foot_scale,
        pelvis_scale=float(np.linalg.norm(segments["hat"].distal_joint_m) / np.linalg.norm(generic["hip_r"])),
        knee_angle_rad=float(data["coordinates"][knee_coordinate]["default"]),
        knee_centre_deviation_m=knee_centre_deviation_m(model))
