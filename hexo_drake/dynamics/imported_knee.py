"""Seated-knee inverse dynamics on an imported OpenSim knee (:mod:`hexo_drake.models.opensim_import`): the gait2392
knee as OpenSim has it, tibia translations coupled to the angle by splines (Yamaguchi & Zajac 1989), instead of
hexo's fixed-axis pin (:class:`hexo_drake.dynamics.inverse.KneeInverseDynamics`, whose gravity term differs from
OpenSim's by ≈ 3 % of the torque range on a seated sinusoid because the pin ignores the translation).

The model must have one coordinate, ``knee_angle_r`` or ``knee_angle_l`` (a seated derivative such as OpenSim's
``gait2392_knee_seated_5musc.osim``: everything but the knee welded). Signs at this edge follow the knee's
convention (:mod:`hexo_drake.models.seated_knee`): θ = −knee_angle (flexion positive) and torques positive in
flexion, so τ = −(OpenSim's knee_angle moment). Interface and meaning as ``KneeInverseDynamics.torque``.
"""

import numpy as np

from hexo_drake.errors import HexoInputError
from hexo_drake.models.joint_limits import JointStop
from hexo_drake.models.opensim_import import OpensimModel


class ImportedKneeInverseDynamics:
    """τ_ID (N·m, flexion positive) of a one-coordinate imported knee, frame by frame through Drake (coupled-joint
    projection, :meth:`OpensimModel.inverse_dynamics`)."""

    def __init__(self, model: OpensimModel, stop: JointStop | None = None):
        if len(model.coordinates) != 1 or model.coordinates[0] not in ("knee_angle_r", "knee_angle_l"):
            raise HexoInputError(f"model {model.description.name}: a seated knee needs exactly one coordinate, "
                                 f"knee_angle_r or knee_angle_l; it has {list(model.coordinates)} (a gait2392-family "
                                 "seated derivative, everything but the knee welded, as gait2392_knee_seated_5musc.osim)")
        if model.description.data["coordinates"][model.coordinates[0]].get("locked"):
            raise HexoInputError(f"model {model.description.name}: its coordinate {model.coordinates[0]} is locked; "
                                 "a seated knee moves")
        self.model, self.stop = model, stop

    def gravity_torque(self, theta) -> np.ndarray:
        """G(θ), the gravity torque on the knee (N·m, flexion positive)."""
        theta = np.atleast_1d(np.asarray(theta, float))
        return self.model.inverse_dynamics(-theta[:, None], 0 * theta[:, None], 0 * theta[:, None])[:, 0]

    def torque(self, theta, thetadot, thetaddot, external_Nm=0.0, include_stop: bool = True) -> np.ndarray:
        theta, thetadot, thetaddot = (np.atleast_1d(np.asarray(a, float)) for a in (theta, thetadot, thetaddot))
        tau = -self.model.inverse_dynamics(-theta[:, None], -thetadot[:, None], -thetaddot[:, None])[:, 0]
        tau = tau - external_Nm
        if include_stop and self.stop is not None:
            tau = tau - self.stop.torque(theta, thetadot)
        return tau
