"""The seated knee of an imported OpenSim model as a plant that simulates forward, its spline-coupled knee exact.

gait2392's knee (Yamaguchi & Zajac 1989; Delp et al. 1990) is a CustomJoint whose tibia translations are splines of
the knee angle; :mod:`hexo_drake.models.opensim_import` keeps it as a chain of Drake joints with the coupling
s = f(q) imposed on the kinematics, and its inverse dynamics are exact
(:class:`~hexo_drake.dynamics.imported_knee.ImportedKneeInverseDynamics`). Drake cannot integrate that chain (it
has no spline coupler), so the forward plant here is the knee's one degree of freedom itself, a LeafSystem with
state [θ, θ̇] whose dynamics are the coupled chain's projected on the coupling (virtual work, as for the inverse
dynamics). For one coordinate with a scleronomic coupling the equation of motion has exactly this form (seed
Borgonovi et al. Eq. 2 solved for θ̈, as Eq. 8 integrates it):

    τ = M(θ) θ̈ + c(θ) θ̇² − G(θ),   M = Jᵀ M_s(f(θ)) J > 0,   c = ½ M'(θ)

(the chain's Coriolis terms and the coupling's f''(θ) θ̇² are both quadratic in θ̇ = ṡ / J). The three functions
of θ are read off the exact coupled inverse dynamics (τ_ID is affine in θ̈ and in θ̇²: −G = τ_ID(θ, 0, 0),
M − G = τ_ID(θ, 0, 1), c − G = τ_ID(θ, 1, 0)) on a :data:`GRID_STEP_DEG` grid over :data:`GRID_RANGE_DEG` (the
knee's reachable range and a margin) and interpolated by cubic splines between the coupling splines' knots
(where the coupling's f'' may jump), because the chain's inverse dynamics cost ≈ 0.9 ms per call in Python and
an integrator calls the derivatives tens of thousands of times (the tables: ≈ 7 µs). The interpolation error is
measured at construction at every grid midpoint against the exact functions (:attr:`CoupledKneeDynamics.
table_error`, relative to each function's largest magnitude; the construction fails above
:data:`TABLE_TOLERANCE`): for gait2392_knee_seated 3e-11 (M), 3e-10 (c), 1e-11 (G). So no axis is fitted and
nothing is approximated beyond that measured interpolation: the plant simulates OpenSim's coupled knee (θ̈ within
1e-7 of OpenSim's forward dynamics), and the ID/FD round trip closes to the integrator's accuracy (≈ 3e-9 rad over
a 2 s cycle at accuracy 1e-9; ``tests/test_coupled_knee.py``).

The orthosis shank module (:class:`~hexo_drake.models.seated_knee.KneeOrthosis`) is strapped to the shank: here a
body welded to the tibia, its COM ``com_from_knee_m`` distal from the tibia origin along the tibia's long axis
(OpenSim body frame: x anterior, y proximal, z the flexion axis), so it follows the tibia's translation. Signs at
this edge are the knee's (:mod:`hexo_drake.models.seated_knee`): θ = −knee_angle, torques positive in flexion.

Ports as the seated-knee MultibodyPlant's: ``actuation`` (2: human_knee, orthosis_knee, summed on the knee) and
``state`` ([θ, θ̇], depends on the state only).
"""

import bisect
import copy
import functools
import math

import numpy as np
from scipy.interpolate import CubicSpline
from pydrake.systems.framework import ContinuousStateIndex, LeafSystem

from hexo_drake.dynamics.imported_knee import ImportedKneeInverseDynamics
from hexo_drake.errors import HexoInputError
from hexo_drake.models.joint_limits import JointStop
from hexo_drake.models.opensim_import import ModelDescription, OpensimModel, load_model, model_version
from hexo_drake.models.seated_knee import KneeOrthosis

ORTHOSIS_BODY = "orthosis_shank"
GRID_RANGE_DEG = (-30.0, 170.0)
"""Flexion range of the tables: :data:`~hexo_drake.models.seated_knee.KNEE_REACHABLE_DEG` (−25…160°, beyond which
a knee simulation is stopped as diverged) and a margin; outside it the end cubics continue."""
GRID_STEP_DEG = 0.25
TABLE_TOLERANCE = 1e-6
"""Largest interpolation error accepted, relative to the function's largest magnitude over the grid."""


def seated_knee_model(model: str, orthosis: KneeOrthosis = KneeOrthosis()) -> OpensimModel:
    """The imported seated-knee model ``model`` (as :func:`~hexo_drake.models.opensim_import.load_model` takes it)
    with the orthosis shank module welded to its tibia (module doc); ``orthosis.mass_kg = 0`` adds nothing. The
    model must have one coordinate, ``knee_angle_r`` or ``knee_angle_l``."""
    imported = load_model(model)
    ImportedKneeInverseDynamics(imported)  # one coordinate, a knee angle: else one error naming the model
    if orthosis.mass_kg == 0:
        return imported
    data = copy.deepcopy(imported.description.data)
    side = imported.coordinates[0][-1]
    tibia = f"tibia_{side}"
    if tibia not in data["bodies"]:
        raise HexoInputError(f"model {imported.description.name}: no body {tibia} to strap the orthosis to "
                             "(a gait2392-family knee moves the tibia)")
    if ORTHOSIS_BODY in data["bodies"]:
        raise HexoInputError(f"model {imported.description.name}: already has a body named {ORTHOSIS_BODY}")
    i = orthosis.inertia_about_com_kg_m2
    data["bodies"][ORTHOSIS_BODY] = {"mass_kg": orthosis.mass_kg, "com_m": [0.0, -orthosis.com_from_knee_m, 0.0],
                                     "inertia_kg_m2": [i, 0.05 * i, i, 0.0, 0.0, 0.0]}
    zero = {"translation_m": [0.0, 0.0, 0.0], "orientation_rad": [0.0, 0.0, 0.0]}
    data["joints"].append({"name": "orthosis_strap", "type": "WeldJoint", "parent": tibia, "child": ORTHOSIS_BODY,
                           "parent_offset": zero, "child_offset": zero, "axes": []})
    return OpensimModel(ModelDescription(data))


def _function_knots(model: OpensimModel) -> list[float]:
    """The knots (OpenSim coordinate values) of every spline of the model's coupled joints."""
    return [x for joint in model.description.chain() if joint["function"] and joint["function"]["type"] == "hermite"
            for x in joint["function"]["x"]]


class CoupledKneeDynamics:
    """M(θ), c(θ), G(θ) of an imported coupled knee: exact (:meth:`exact_terms`) and tabulated (:meth:`terms`),
    with the tabulation's measured error (module doc)."""

    def __init__(self, model: OpensimModel):
        self.name = model.description.name
        self.inverse = ImportedKneeInverseDynamics(model)
        lo, hi = (math.radians(v) for v in GRID_RANGE_DEG)
        knots, pieces, errors = [lo], [], {"M": 0.0, "c": 0.0, "G": 0.0}
        breaks = sorted({lo, hi} | {-x for x in _function_knots(model) if lo < -x < hi})
        for a, b in zip(breaks[:-1], breaks[1:]):  # each a polynomial piece of the coupling: smooth inside
            grid = np.linspace(a, b, max(2, math.ceil((b - a) / math.radians(GRID_STEP_DEG))) + 1)
            inside = grid + np.r_[1e-12, np.zeros(len(grid) - 2), -1e-12]  # each end's one-sided value
            splines = [CubicSpline(grid, values) for values in self.exact_terms(inside)]
            middle = 0.5 * (grid[1:] + grid[:-1])
            for name, spline, exact in zip(errors, splines, self.exact_terms(middle)):
                errors[name] = max(errors[name], float(np.max(np.abs(spline(middle) - exact))))
            knots.extend(grid[1:].tolist())
            pieces.extend(np.stack([spline.c for spline in splines], axis=-1).transpose(1, 2, 0).tolist())
        exact = self.exact_terms(np.array(knots))
        if not np.min(exact[0]) > 0:
            raise HexoInputError(f"model {self.name}: its knee moves no mass (inertia {np.min(exact[0]):.3g} kg·m² at "
                                 f"{math.degrees(knots[int(np.argmin(exact[0]))]):.0f}° flexion)")
        scale = dict(zip(errors, (float(np.max(np.abs(v))) for v in exact)))
        self.table_error = {name: errors[name] / scale[name] for name in errors}
        """Interpolation error of M, c, G at the grid midpoints, relative to each one's largest magnitude."""
        worst = max(self.table_error, key=self.table_error.get)
        if self.table_error[worst] > TABLE_TOLERANCE:
            raise HexoInputError(f"model {self.name}: the coupled knee's {worst}(θ) is not smooth enough to tabulate "
                                 f"({self.table_error[worst]:.2g} relative error at {GRID_STEP_DEG}° steps)")
        self._knots = knots
        self._pieces = pieces  # per interval: the (M, c, G) cubics' coefficients, highest power first
        self._knot_array, self._piece_array = np.array(knots), np.array(pieces)

    def exact_terms(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M(θ) (kg·m²), c(θ) (kg·m²) and G(θ) (N·m) of the module doc from the coupled inverse dynamics."""
        theta = np.asarray(theta, float)
        zero, one = np.zeros_like(theta), np.ones_like(theta)
        tau = self.inverse.torque(np.r_[theta, theta, theta], np.r_[zero, zero, one], np.r_[zero, one, zero],
                                  include_stop=False).reshape(3, -1)
        return tau[1] - tau[0], tau[2] - tau[0], -tau[0]

    def terms(self, theta: float) -> tuple[float, float, float]:
        """The tabulated M(θ), c(θ), G(θ) at one angle (module doc)."""
        knots = self._knots
        i = min(max(bisect.bisect_right(knots, theta) - 1, 0), len(knots) - 2)
        x = theta - knots[i]
        return tuple(((a * x + b) * x + c) * x + d for a, b, c, d in self._pieces[i])

    def terms_of(self, theta: np.ndarray) -> np.ndarray:
        """:meth:`terms` at many angles, vectorised: rows M, c, G."""
        theta = np.asarray(theta, float)
        i = np.clip(np.searchsorted(self._knot_array, theta, side="right") - 1, 0, len(self._knots) - 2)
        x = (theta - self._knot_array[i])[:, None]
        a, b, c, d = np.moveaxis(self._piece_array[i], -1, 0)
        return (((a * x + b) * x + c) * x + d).T

    def acceleration(self, theta: float, thetadot: float, torque: float) -> float:
        """θ̈ under the knee torque ``torque`` (N·m, flexion positive)."""
        inertia, velocity, gravity = self.terms(theta)
        return (torque - velocity * thetadot * thetadot + gravity) / inertia


class CoupledKneeInverseDynamics:
    """Eq. 2 on the coupled knee's tables, vectorised over a trajectory: τ_ID = M θ̈ + c θ̇² − G − τ_ext − τ_stop (N·m,
    flexion positive). The same interface and meaning as :class:`~hexo_drake.dynamics.inverse.KneeInverseDynamics`,
    and the same function as :class:`~hexo_drake.dynamics.imported_knee.ImportedKneeInverseDynamics` to the tables'
    measured error (≈ 1e-9 relative), at numpy speed (a study's calibration evaluates it hundreds of times)."""

    def __init__(self, dynamics: CoupledKneeDynamics, stop: JointStop | None = None):
        self.dynamics, self.stop = dynamics, stop

    def gravity_torque(self, theta) -> np.ndarray:
        """G(θ), the gravity torque on the knee (N·m, flexion positive)."""
        return self.dynamics.terms_of(np.atleast_1d(theta))[2]

    def torque(self, theta, thetadot, thetaddot, external_Nm=0.0, include_stop: bool = True) -> np.ndarray:
        theta, thetadot, thetaddot = (np.atleast_1d(np.asarray(a, float)) for a in (theta, thetadot, thetaddot))
        inertia, velocity, gravity = self.dynamics.terms_of(theta)
        tau = inertia * thetaddot + velocity * thetadot**2 - gravity - external_Nm
        if include_stop and self.stop is not None:
            tau = tau - self.stop.torque(theta, thetadot)
        return tau


@functools.lru_cache(maxsize=8)
def _dynamics(model: str, orthosis: KneeOrthosis, version) -> CoupledKneeDynamics:
    return CoupledKneeDynamics(seated_knee_model(model, orthosis))


def coupled_knee_dynamics(model: str, orthosis: KneeOrthosis = KneeOrthosis()) -> CoupledKneeDynamics:
    """:class:`CoupledKneeDynamics` of :func:`seated_knee_model`, cached per model file version."""
    return _dynamics(str(model), orthosis, model_version(model))


class CoupledKneePlant(LeafSystem):
    """θ̈ = (τ_human + τ_orthosis − c(θ) θ̇² + G(θ)) / M(θ) of an imported coupled knee (module doc; Eqs. 2, 8)."""

    def __init__(self, dynamics: CoupledKneeDynamics):
        super().__init__()
        self.dynamics = dynamics
        self.set_name("plant")
        self.DeclareContinuousState(1, 1, 0)
        self._actuation = self.DeclareVectorInputPort("actuation", 2)
        self._state = self.DeclareStateOutputPort("state", ContinuousStateIndex(0))

    def get_actuation_input_port(self):
        return self._actuation

    def get_state_output_port(self):
        return self._state

    def DoCalcTimeDerivatives(self, context, derivatives):
        theta, thetadot = context.get_continuous_state_vector().CopyToVector()
        actuation = self._actuation.Eval(context)
        thetaddot = self.dynamics.acceleration(theta, thetadot, actuation[0] + actuation[1])
        derivatives.get_mutable_vector().SetFromVector([thetadot, thetaddot])
