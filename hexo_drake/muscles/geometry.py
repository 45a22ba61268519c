"""Knee musculotendon geometry and Thelen2003 parameters of gait2392, scaled to a subject.

Data: ``hexo_drake/data/gait2392_knee_muscles.json``, written by ``scripts/fit_muscle_geometry.py`` from
OpenSim gait2392 (Delp et al. 1990, IEEE TBME 37:757-767; CC BY 3.0). Each muscle's length is a
polynomial l_mt(θ, h) = Σ_ij c_ij θ^i h^j in knee flexion θ and hip flexion h (rad; one-joint muscles
have no h terms), fitted over θ = 0..120 deg and h = -10..120 deg (gastrocnemii at ankle neutral).

Conventions (DESIGN §4): θ = knee flexion, 0 at full extension, positive flexing; the moment arm is
r_flex(θ) = -∂l_mt/∂θ, the analytic derivative of the length fit, positive for flexors (hamstrings)
and negative for extensors (quadriceps), so τ = Σ F r_flex is positive in flexion. OpenSim's moment
arm (positive = extension moment) is -r_flex; :func:`muscle_table` reports that sign.

Scaling rule: OpenSim's Scale tool moves each path point with its body and scales l_opt and l_ts by
the ratio of scaled to unscaled musculotendon length. With per-segment length scales s_k (pelvis,
thigh, shank, foot from :func:`hexo_drake.models.anthropometry.segment_length_scale`) hexo scales each
muscle's l_mt, r_flex, l_opt and l_ts by one factor s_m = Π_k s_k^e_k, with exponents
e_k = ∂ln l_mt/∂ln s_k measured in OpenSim (Σ_k e_k = 1; e.g. vasti ≈ 0.96 thigh + 0.04 shank). With
a uniform scale s (only height known), s_m = s exactly, as in OpenSim. F0 is not scaled (neither
does the Scale tool).

An imported OpenSim model (``model=``: a shipped name, an imported ``.json`` or an ``.osim``,
:mod:`hexo_drake.models.opensim_import`) carries its own knee muscles, fitted the same way at import
(:mod:`hexo_drake.muscles.opensim_fit`): :func:`knee_muscles` then takes the model's muscles, names and
parameters as they are — the model is the subject's scaled body, so no scaling rule applies. A model
without a hip coordinate (a seated derivative) has its muscles at its own hip posture only.

Range: the public functions here raise :class:`HexoInputError` for a knee angle outside the fitted
0..120 deg (a polynomial is not to be trusted outside its data) or a hip angle outside -10..120 deg.
Inside a simulation (:meth:`MuscleSet.geometry`, used by ``HillMuscles``) the length is continued
linearly beyond the ends (constant moment arm), so a step slightly past a joint limit does not abort
the integrator.
"""

import dataclasses
import functools
import json
import math
from importlib import resources

import numpy as np
import pandas as pd
from numba import njit
from numba.extending import register_jitable

from hexo_drake.errors import HexoInputError
from hexo_drake.models.anthropometry import segment_length_scale
from hexo_drake.models.opensim_import import load_description, model_version
from hexo_drake.models.subject import Subject
from hexo_drake.muscles.curves import ThelenCurveParameters

EMG_MUSCLES = ("semiten_r", "bifemlh_r", "vas_lat_r", "vas_med_r", "rect_fem_r")
"""The five muscles of Borgonovi et al. §2.1 (ST, BF, VL, VM, RF), in OpenSim's names."""
OTHER_KNEE_MUSCLES = ("vas_int_r", "bifemsh_r", "semimem_r", "grac_r", "sar_r", "med_gas_r", "lat_gas_r",
                      "tfl_r")
"""The other gait2392 muscles that cross the knee (gastrocnemii fitted at ankle neutral only)."""
SEATED_HIP_DEG = 90.0
_TOLERANCE_RAD = 1e-9


@functools.cache
def gait2392_knee_muscle_data() -> dict:
    """The fitted gait2392 knee-muscle data, with provenance (see the module doc)."""
    return json.loads(resources.files("hexo_drake.data").joinpath("gait2392_knee_muscles.json").read_text())


def knee_muscle_data(model: str | None = None) -> dict:
    """The fitted knee-muscle data of gait2392 (``model`` None) or of an imported OpenSim model (module doc)."""
    if model is None:
        return gait2392_knee_muscle_data()
    return _imported_muscle_data(str(model), model_version(model))


@functools.lru_cache(maxsize=8)
def _imported_muscle_data(model: str, version) -> dict:
    description = load_description(model)
    data = description.data.get("knee_muscles")
    if data is None:
        raise HexoInputError(f"model {description.name}: no knee muscles (none of its muscles crosses the knee, or "
                             "it was imported before muscles were: import its .osim again)")
    return data


def knee_range_rad(model: str | None = None) -> tuple[float, float]:
    """Knee flexion range of the fit (rad)."""
    lo, hi = knee_muscle_data(model)["fit"]["knee_range_deg"]
    return math.radians(lo), math.radians(hi)


def _muscle(name: str, model: str | None = None) -> dict:
    muscles = knee_muscle_data(model)["muscles"]
    if name not in muscles:
        where = "gait2392" if model is None else f"model {model}"
        raise HexoInputError(f"muscle {name!r} is not a fitted {where} knee muscle; expected one of "
                             f"{list(muscles)}")
    return muscles[name]


def _check_angle(field: str, angle_rad, lo: float, hi: float) -> None:
    values = np.asarray(angle_rad, dtype=object).ravel()
    if any(not lo - _TOLERANCE_RAD <= v <= hi + _TOLERANCE_RAD for v in values):
        raise HexoInputError(f"{field} must be within the fitted range [{math.degrees(lo):g}, "
                             f"{math.degrees(hi):g}] deg")


def length_scale(subject: Subject, name: str) -> float:
    """s_m = Π_k s_k^e_k, the factor on l_mt, r_flex, l_opt and l_ts of muscle ``name`` (module doc)."""
    exponents = _muscle(name)["segment_scale_exponents"]
    return math.prod(segment_length_scale(subject, segment) ** e for segment, e in exponents.items())


def knee_polynomial(name: str, hip_rad: float, model: str | None = None) -> np.ndarray:
    """Unscaled coefficients c_i of l_mt(θ) = Σ_i c_i θ^i (m) at hip flexion ``hip_rad`` (a model without a hip
    coordinate: its own hip, ``hip_rad`` unused)."""
    hip_range = knee_muscle_data(model)["fit"]["hip_range_deg"]
    if hip_range is not None:
        _check_angle("hip_flexion", hip_rad, *(math.radians(d) for d in hip_range))
    c = np.array(_muscle(name, model)["coefficients"])
    return c @ hip_rad ** np.arange(c.shape[1])


@register_jitable
def length_and_moment_arm(coefficients, knee_range, theta):
    """(l_mt, r_flex) of one muscle at knee flexion θ (float, AutoDiffXd, or inside numba-compiled
    code): the polynomial l_mt(θ) = Σ c_i θ^i and r_flex = -dl_mt/dθ by Horner's rule at θ clamped
    to the fitted range, continued linearly beyond it (constant r_flex)."""
    lo, hi = knee_range
    inside = theta if theta > lo else lo
    inside = inside if inside < hi else hi
    degree = len(coefficients) - 1
    length = coefficients[degree] + 0.0 * inside
    slope = 0.0 * inside
    for i in range(degree - 1, -1, -1):
        slope = slope * inside + length
        length = length * inside + coefficients[i]
    return length + slope * (theta - inside), -slope


@njit(cache=True)
def _geometry_of_samples(coefficients, knee_range, theta):
    """:func:`length_and_moment_arm` of every muscle (rows of ``coefficients``) at every angle."""
    n, m = coefficients.shape[0], theta.shape[0]
    length, r_flex = np.empty((n, m)), np.empty((n, m))
    for i in range(n):
        for k in range(m):
            length[i, k], r_flex[i, k] = length_and_moment_arm(coefficients[i], knee_range, theta[k])
    return length, r_flex


@dataclasses.dataclass(frozen=True)
class MuscleSet:
    """Knee muscles as ``HillMuscles`` needs them, at one hip angle, scaled to a subject.

    Per-muscle tuples (OpenSim order of ``names``): F0 ``max_isometric_force_N``, l_opt
    ``optimal_fiber_length_m``, l_ts ``tendon_slack_length_m``, φ0 ``pennation_at_optimal_rad``,
    v_max ``max_contraction_velocity_lopt_per_s`` (optimal fibre lengths per second), α ``alpha``
    (Borgonovi et al. Eq. 6 scale factor, default 1), ``is_flexor`` (sign of the mean r_flex over the
    fitted knee range at this hip) and ``length_coefficients_m`` (scaled c_i of l_mt(θ) = Σ c_i θ^i).
    Defaults come from gait2392 (Delp et al. 1990) through :func:`knee_muscles`.
    """

    names: tuple[str, ...]
    max_isometric_force_N: tuple[float, ...]
    optimal_fiber_length_m: tuple[float, ...]
    tendon_slack_length_m: tuple[float, ...]
    pennation_at_optimal_rad: tuple[float, ...]
    max_contraction_velocity_lopt_per_s: tuple[float, ...]
    alpha: tuple[float, ...]
    is_flexor: tuple[bool, ...]
    length_coefficients_m: tuple[tuple[float, ...], ...]
    hip_flexion_rad: float
    knee_range_rad: tuple[float, float]
    curves: ThelenCurveParameters = ThelenCurveParameters()

    def __post_init__(self):
        n = len(self.names)
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, tuple) and field.name != "knee_range_rad" and len(value) != n:
                raise HexoInputError(f"MuscleSet.{field.name} has {len(value)} entries for {n} muscles")
        for name, a in zip(self.names, self.alpha):
            if not a > 0:
                raise HexoInputError(f"alpha.{name} must be > 0, got {a}")

    def geometry(self, theta):
        """(l_mt, r_flex) at θ (rad; float, AutoDiffXd or an array of m angles), each shape (n,) or
        (n, m), without a range check: beyond the fitted range l_mt continues linearly (constant
        r_flex), see the module doc."""
        if isinstance(theta, (float, np.floating)) or (isinstance(theta, np.ndarray) and theta.dtype.kind == "f"):
            samples = np.atleast_1d(np.asarray(theta, dtype=float))
            length, r_flex = _geometry_of_samples(self._coefficients, self.knee_range_rad, samples)
            return (length[:, 0], r_flex[:, 0]) if np.ndim(theta) == 0 else (length, r_flex)
        pairs = [length_and_moment_arm(c, self.knee_range_rad, theta) for c in self._coefficients]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])

    @functools.cached_property
    def _coefficients(self) -> np.ndarray:
        """The l_mt polynomial coefficients as an (n, degree + 1) array (computed once)."""
        return np.array(self.length_coefficients_m)

    def _evaluate(self, theta_rad, which: int) -> np.ndarray:
        _check_angle("knee_flexion", theta_rad, *self.knee_range_rad)
        return self.geometry(np.asarray(theta_rad) if np.ndim(theta_rad) else theta_rad)[which]

    def l_mt(self, theta_rad) -> np.ndarray:
        """Musculotendon lengths (m): shape (n,) for scalar θ (rad), (n, m) for m angles."""
        return self._evaluate(theta_rad, 0)

    def r_flex(self, theta_rad) -> np.ndarray:
        """Knee moment arms r_flex = -dl_mt/dθ (m, positive for flexors), shaped as :meth:`l_mt`."""
        return self._evaluate(theta_rad, 1)


def _curve_parameters(names, model: str | None = None) -> ThelenCurveParameters:
    keys = {"kshape_active": "KshapeActive", "kshape_passive": "KshapePassive",
            "fmax_muscle_strain": "FmaxMuscleStrain", "af": "Af", "flen": "Flen",
            "fmax_tendon_strain": "FmaxTendonStrain"}
    sets = {tuple(_muscle(n, model)["thelen2003"][v] for v in keys.values()) for n in names}
    if len(sets) != 1:
        raise HexoInputError(f"muscles {list(names)} have different Thelen curve shapes; HillMuscles needs one")
    return ThelenCurveParameters(**dict(zip(keys, sets.pop())))


def knee_muscles(subject: Subject, names=EMG_MUSCLES, hip_deg: float = SEATED_HIP_DEG,
                 alpha: dict[str, float] | None = None, model: str | None = None) -> MuscleSet:
    """The gait2392 knee muscles ``names`` scaled to ``subject`` at hip flexion ``hip_deg``; with ``model``, the
    imported OpenSim model's own muscles ``names``, unscaled (module doc). ``names`` None: the five EMG muscles, or
    with ``model`` all its knee muscles.

    ``alpha`` maps muscle names to Borgonovi et al. Eq. 6 scale factors (missing names: 1).
    """
    if names is None:
        names = EMG_MUSCLES if model is None else tuple(knee_muscle_data(model)["muscles"])
    names = tuple(names)
    alpha = dict(alpha or {})
    for key in alpha:
        if key not in names:
            raise HexoInputError(f"alpha.{key}: not one of the muscles {list(names)}")
    hip_rad = math.radians(hip_deg)
    records = [_muscle(n, model) for n in names]
    scales = [length_scale(subject, n) if model is None else 1.0 for n in names]
    coefficients = [tuple(knee_polynomial(n, hip_rad, model) * s) for n, s in zip(names, scales)]
    knee_range = knee_range_rad(model)
    grid = np.linspace(*knee_range, 61)
    mean_r_flex = [-np.mean(np.polynomial.polynomial.polyval(grid, np.polynomial.polynomial.polyder(c)))
                   for c in coefficients]
    thelen = [r["thelen2003"] for r in records]
    return MuscleSet(
        names=names,
        max_isometric_force_N=tuple(t["max_isometric_force_N"] for t in thelen),
        optimal_fiber_length_m=tuple(t["optimal_fiber_length_m"] * s for t, s in zip(thelen, scales)),
        tendon_slack_length_m=tuple(t["tendon_slack_length_m"] * s for t, s in zip(thelen, scales)),
        pennation_at_optimal_rad=tuple(t["pennation_angle_at_optimal_rad"] for t in thelen),
        max_contraction_velocity_lopt_per_s=tuple(t["max_contraction_velocity_lopt_per_s"] for t in thelen),
        alpha=tuple(float(alpha.get(n, 1.0)) for n in names),
        is_flexor=tuple(bool(r > 0) for r in mean_r_flex),
        length_coefficients_m=tuple(coefficients),
        hip_flexion_rad=hip_rad,
        knee_range_rad=knee_range,
        curves=_curve_parameters(names, model),
    )


def muscle_table(subject: Subject, knee_deg: list[float], hip_deg: float = SEATED_HIP_DEG,
                 names=None, model: str | None = None) -> pd.DataFrame:
    """Tidy table, one row per muscle and knee angle: ``muscle`` (OpenSim name), ``knee_flexion_deg``,
    ``mt_length_m`` and ``moment_arm_m`` (OpenSim's sign: positive = extension moment, = -r_flex); ``names``
    default: the five EMG muscles, or all the ``model``'s knee muscles (:func:`knee_muscles`)."""
    muscles = knee_muscles(subject, names, hip_deg, model=model)
    names = muscles.names
    theta = np.radians(np.asarray(knee_deg, dtype=float).ravel())
    length, r_flex = muscles.l_mt(theta), muscles.r_flex(theta)
    return pd.DataFrame({
        "muscle": np.repeat(names, len(theta)),
        "knee_flexion_deg": np.tile(np.degrees(theta), len(names)),
        "mt_length_m": length.ravel(),
        "moment_arm_m": -r_flex.ravel(),
    })
