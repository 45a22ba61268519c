"""Knee-muscle geometry and parameters of an OpenSim model, fitted into hexo's representation
(:mod:`hexo_drake.muscles.geometry`): needs the ``opensim`` extra, and runs only where a model is read — by
``scripts/fit_muscle_geometry.py`` (gait2392, shipped) and by the import of a user's model
(:func:`hexo_drake.models.opensim_import.import_osim`), so that run time needs no OpenSim.

Per muscle (Delp et al. 1990, IEEE TBME 37:757-767, for gait2392; the model's own paths for any other):

- samples the musculotendon length l_mt and OpenSim's knee moment arm (``computeMomentArm``) on a grid of knee
  flexion θ over :data:`KNEE_RANGE_DEG` and, for muscles whose length depends on the hip (found by sampling, not
  by a list), hip flexion over :data:`HIP_RANGE_DEG`; every other coordinate at 0 (hip adduction and rotation,
  ankle neutral: a gastrocnemius is fitted at ankle 0 only). A model without a hip flexion coordinate (a seated
  derivative, the hip welded) is sampled at its own hip posture;
- fits l_mt(θ, h) = Σ_ij c[i][j] θ^i h^j (θ knee flexion, h hip flexion, both rad; degree :data:`KNEE_DEGREE` in
  θ, :data:`HIP_DEGREE` in h, or θ alone for one-joint muscles) by least squares on the length AND on the moment
  arm, so that the analytic derivative r_flex = −∂l_mt/∂θ, which hexo uses as the moment arm, follows OpenSim's
  moment arm too (OpenSim's lengths jump by up to ~0.4 mm where a ConditionalPathPoint switches, so the length
  alone pins the slope poorly there); a moment-arm residual of 1 mm weighs as much as a length residual of
  :data:`SLOPE_WEIGHT_RAD` × 1 mm;
- reads the muscle's parameters: F0, l_opt, l_ts, pennation at l_opt and v_max from OpenSim's ``Muscle``, and the
  Thelen 2003 curve shapes and activation time constants from a ``Thelen2003Muscle``; another muscle class (the
  Millard 2012 muscles of gait10dof18musc) gets the curve shapes of :class:`~hexo_drake.muscles.curves.
  ThelenCurveParameters` (gait2392's Thelen 2003 values), which ``curve_source`` records.

Conventions at this edge: OpenSim knee_angle = −θ; hip_flexion = h; OpenSim's moment arm is positive for an
extension moment, hexo's r_flex = −dl_mt/dθ is positive for flexors (DESIGN §4).
"""

import dataclasses
import math

import numpy as np

from hexo_drake.errors import HexoInputError
from hexo_drake.muscles.curves import ThelenCurveParameters

KNEE_RANGE_DEG = (0.0, 120.0)
"""Knee flexion fitted (gait2392's knee_angle range is −120…10°)."""
HIP_RANGE_DEG = (-10.0, 120.0)
KNEE_DEGREE = 7
HIP_DEGREE = 5
SLOPE_WEIGHT_RAD = 0.1
SEATED_HIP_DEG = 90.0
CROSSING_TOLERANCE_M = 1e-6
"""A muscle crosses the knee if its length changes by more than this over the knee range."""


@dataclasses.dataclass(frozen=True)
class FitGrid:
    """Sampling steps (deg) of the fits, lengths on the grid and moment arms on every ``arm_stride``-th knee and hip
    angle of it: the shipped gait2392 fit uses 1° × 2.5°, both; an import 2° × 5°, moment arms at 4° × 10° (OpenSim's
    moment arm costs ≈ 0.3-0.6 ms per muscle and state, a length a fortieth of it)."""

    knee_step_deg: float = 1.0
    hip_step_deg: float = 2.5
    arm_stride: int = 1

    def knee_rad(self, lo_deg: float = KNEE_RANGE_DEG[0], hi_deg: float = KNEE_RANGE_DEG[1]) -> np.ndarray:
        return np.radians(np.arange(lo_deg, hi_deg + self.knee_step_deg / 2, self.knee_step_deg))

    def hip_rad(self) -> np.ndarray:
        lo, hi = HIP_RANGE_DEG
        return np.radians(np.arange(lo, hi + self.hip_step_deg / 2, self.hip_step_deg))


IMPORT_GRID = FitGrid(knee_step_deg=2.0, hip_step_deg=5.0, arm_stride=2)


def rest_state(model):
    """A state with every coordinate at 0 (module doc)."""
    state = model.initSystem()
    for coordinate in model.getCoordinateSet():
        coordinate.setValue(state, 0.0, False)
    return state


def sample(model, state, names, knee_rad, hip_rad, knee: str = "knee_angle_r", hip: str | None = "hip_flexion_r",
           arm_stride: int = 1):
    """l_mt (m), shape (muscle, hip, knee), and r_flex = −OpenSim moment arm (m) at every ``arm_stride``-th hip and
    knee angle; ``hip`` None keeps the model's hip."""
    coordinates = model.getCoordinateSet()
    knee_coordinate = coordinates.get(knee)
    hip_coordinate = None if hip is None else coordinates.get(hip)
    muscles = [model.getMuscles().get(name) for name in names]
    length = np.empty((len(names), len(hip_rad), len(knee_rad)))
    r_flex = np.empty((len(names), len(hip_rad[::arm_stride]), len(knee_rad[::arm_stride])))
    for j, h in enumerate(hip_rad):
        if hip_coordinate is not None:
            hip_coordinate.setValue(state, float(h), False)
        for i, theta in enumerate(knee_rad):
            knee_coordinate.setValue(state, -float(theta), False)
            model.realizePosition(state)
            arms = i % arm_stride == 0 and j % arm_stride == 0
            for k, muscle in enumerate(muscles):
                length[k, j, i] = muscle.getLength(state)
                if arms:
                    r_flex[k, j // arm_stride, i // arm_stride] = -muscle.computeMomentArm(state, knee_coordinate)
    return length, r_flex


def lengths(model, state, names, knee_rad, hip_rad, knee: str = "knee_angle_r", hip: str | None = "hip_flexion_r"):
    """l_mt (m) only, shape (muscle, hip, knee) (cheap: no moment arms)."""
    coordinates = model.getCoordinateSet()
    muscles = [model.getMuscles().get(name) for name in names]
    out = np.empty((len(names), len(hip_rad), len(knee_rad)))
    for j, h in enumerate(hip_rad):
        if hip is not None:
            coordinates.get(hip).setValue(state, float(h), False)
        for i, theta in enumerate(knee_rad):
            coordinates.get(knee).setValue(state, -float(theta), False)
            model.realizePosition(state)
            out[:, j, i] = [muscle.getLength(state) for muscle in muscles]
    return out


def depends_on_hip(model, state, names, knee: str = "knee_angle_r", hip: str | None = "hip_flexion_r") -> list[bool]:
    """Whether each muscle's length changes with hip flexion (two hip angles, knee 45°); all False without a hip."""
    if hip is None:
        return [False] * len(names)
    length = lengths(model, state, names, np.radians([45.0]), np.radians([0.0, 60.0]), knee, hip)
    return [bool(abs(length[k, 1, 0] - length[k, 0, 0]) > 1e-9) for k in range(len(names))]


def knee_crossing_muscles(model, state, knee: str, hip: str | None) -> list[str]:
    """The model's muscles whose length changes with the knee angle (by > :data:`CROSSING_TOLERANCE_M`), in the
    model's order."""
    names = [m.getName() for m in model.getMuscles()]
    length = lengths(model, state, names, np.radians(np.linspace(*KNEE_RANGE_DEG, 7)), np.zeros(1), knee, hip)
    return [n for k, n in enumerate(names) if np.ptp(length[k]) > CROSSING_TOLERANCE_M]


def design(knee_rad, hip_rad, knee_degree, hip_degree) -> tuple[np.ndarray, np.ndarray]:
    """Rows of θ^i h^j (column i*(hip_degree+1)+j) and of their −∂/∂θ, over the (hip, knee) grid."""
    theta, hip = (g.ravel() for g in np.meshgrid(knee_rad, hip_rad))
    i, j = np.divmod(np.arange((knee_degree + 1) * (hip_degree + 1)), hip_degree + 1)
    values = theta[:, None] ** i * hip[:, None] ** j
    slopes = -(i * theta[:, None] ** np.maximum(i - 1, 0)) * hip[:, None] ** j
    return values, slopes


def fit(length, r_flex, knee_rad, hip_rad, knee_degree, hip_degree, arm_stride: int = 1) -> dict:
    """Least-squares coefficients c[i][j] of one muscle's l_mt (grid shape (hip, knee); r_flex at every
    ``arm_stride``-th angle) and residuals."""
    values, _ = design(knee_rad, hip_rad, knee_degree, hip_degree)
    _, slopes = design(knee_rad[::arm_stride], hip_rad[::arm_stride], knee_degree, hip_degree)
    a = np.vstack([values, SLOPE_WEIGHT_RAD * slopes])
    b = np.concatenate([length.ravel(), SLOPE_WEIGHT_RAD * r_flex.ravel()])
    norms = np.linalg.norm(a, axis=0)
    c = np.linalg.lstsq(a / norms, b, rcond=None)[0] / norms
    length_error = values @ c - length.ravel()
    arm_error = slopes @ c - r_flex.ravel()
    return {
        "coefficients": c.reshape(knee_degree + 1, hip_degree + 1).tolist(),
        "fit_rms_length_m": float(np.sqrt(np.mean(length_error**2))),
        "fit_max_length_m": float(np.abs(length_error).max()),
        "fit_rms_r_flex_m": float(np.sqrt(np.mean(arm_error**2))),
        "fit_max_r_flex_m": float(np.abs(arm_error).max()),
    }


def fit_muscles(model, state, names, grid: FitGrid = FitGrid(), knee: str = "knee_angle_r",
                hip: str | None = "hip_flexion_r", knee_range_deg=KNEE_RANGE_DEG) -> dict[str, dict]:
    """Geometry fits of ``names`` (module doc), keyed by muscle name; a two-joint fit needs ``hip``."""
    knee_rad = grid.knee_rad(*knee_range_deg)
    hip_dependent = dict(zip(names, depends_on_hip(model, state, names, knee, hip)))
    fits = {}
    for two_joint in (True, False):
        group = [name for name in names if hip_dependent[name] == two_joint]
        if not group:
            continue
        # one-joint muscles at the seated hip (without a hip coordinate, the model's own posture)
        hip_rad = grid.hip_rad() if two_joint else np.radians([SEATED_HIP_DEG])
        length, r_flex = sample(model, state, group, knee_rad, hip_rad, knee, hip, grid.arm_stride)
        for k, name in enumerate(group):
            fits[name] = {"hip_dependent": two_joint, **fit(length[k], r_flex[k], knee_rad, hip_rad, KNEE_DEGREE,
                                                            HIP_DEGREE if two_joint else 0, grid.arm_stride)}
    return {name: fits[name] for name in names}


def muscle_parameters(opensim, model, names) -> dict[str, dict]:
    """F0, l_opt, l_ts, pennation, v_max and the Thelen 2003 curve shapes of ``names`` (module doc), in the keys of
    ``gait2392_knee_muscles.json``'s ``thelen2003``."""
    defaults = ThelenCurveParameters()
    out = {}
    for name in names:
        muscle = model.getMuscles().get(name)
        thelen = opensim.Thelen2003Muscle.safeDownCast(muscle)
        entry = {
            "max_isometric_force_N": muscle.getMaxIsometricForce(),
            "optimal_fiber_length_m": muscle.getOptimalFiberLength(),
            "tendon_slack_length_m": muscle.getTendonSlackLength(),
            "pennation_angle_at_optimal_rad": muscle.getPennationAngleAtOptimalFiberLength(),
            "max_contraction_velocity_lopt_per_s": muscle.getMaxContractionVelocity(),
        }
        if thelen is not None:
            entry.update(activation_time_constant_s=thelen.getActivationTimeConstant(),
                         deactivation_time_constant_s=thelen.getDeactivationTimeConstant(),
                         FmaxTendonStrain=thelen.get_FmaxTendonStrain(), FmaxMuscleStrain=thelen.get_FmaxMuscleStrain(),
                         KshapeActive=thelen.get_KshapeActive(), KshapePassive=thelen.get_KshapePassive(),
                         Af=thelen.get_Af(), Flen=thelen.get_Flen())
        else:
            entry.update(FmaxTendonStrain=defaults.fmax_tendon_strain, FmaxMuscleStrain=defaults.fmax_muscle_strain,
                         KshapeActive=defaults.kshape_active, KshapePassive=defaults.kshape_passive, Af=defaults.af,
                         Flen=defaults.flen)
        entry["curve_source"] = ("the model's Thelen2003Muscle" if thelen is not None else
                                 f"gait2392's Thelen 2003 shapes (the model's {muscle.getConcreteClassName()} curves "
                                 "are not carried)")
        out[name] = entry
    return out


def model_knee_muscles(opensim, model, path: str, grid: FitGrid = IMPORT_GRID) -> dict | None:
    """The knee muscles of an OpenSim ``model`` (read from ``path``) fitted as ``gait2392_knee_muscles.json`` is
    (module doc): {"knee_coordinate", "hip_coordinate", "fit", "muscles"}; None if it has no knee muscles."""
    coordinates = [c.getName() for c in model.getCoordinateSet()]
    knee = next((c for c in ("knee_angle_r", "knee_angle_l") if c in coordinates), None)
    if knee is None or model.getMuscles().getSize() == 0:
        return None
    hip = f"hip_flexion_{knee[-1]}" if f"hip_flexion_{knee[-1]}" in coordinates else None
    state = rest_state(model)
    names = knee_crossing_muscles(model, state, knee, hip)
    if not names:
        return None
    lo, hi = model.getCoordinateSet().get(knee).getRangeMin(), model.getCoordinateSet().get(knee).getRangeMax()
    knee_range = (max(KNEE_RANGE_DEG[0], round(-math.degrees(hi), 6)), min(KNEE_RANGE_DEG[1], round(-math.degrees(lo), 6)))
    if not knee_range[1] - knee_range[0] >= 30.0:
        raise HexoInputError(f"{path}: coordinate {knee} spans flexion {knee_range[0]:.0f}-{knee_range[1]:.0f} deg; the "
                             "knee muscle fits need at least 30 deg of 0-120")
    fits = fit_muscles(model, state, names, grid, knee, hip, knee_range)
    parameters = muscle_parameters(opensim, model, names)
    return {
        "knee_coordinate": knee, "hip_coordinate": hip,
        "fit": {"basis": "l_mt(theta, hip) = sum_ij coefficients[i][j] * theta**i * hip**j (m, rad)",
                "knee_range_deg": list(knee_range), "knee_step_deg": grid.knee_step_deg,
                "moment_arm_stride": grid.arm_stride,
                "hip_range_deg": list(HIP_RANGE_DEG) if hip is not None else None,
                "hip_step_deg": grid.hip_step_deg if hip is not None else None,
                "knee_degree": KNEE_DEGREE, "hip_degree": HIP_DEGREE,
                "one_joint_muscles": (f"hip degree 0, sampled at hip {SEATED_HIP_DEG} deg" if hip is not None else
                                      "the model has no hip coordinate: every muscle at the model's own hip posture"),
                "slope_weight_rad": SLOPE_WEIGHT_RAD,
                "objective": "least squares on l_mt and on slope_weight_rad * (r_flex - OpenSim's -moment arm)",
                "generator": "hexo_drake.muscles.opensim_fit"},
        "muscles": {name: {**fits[name], "thelen2003": parameters[name]} for name in names},
    }
