"""Model-based balance assistance by the exoskeleton (seed human_exoskeleton_multibody_balance Fig. 1 C-D):
LQR state feedback on the reduced sagittal model, fed by the device's own state estimate.

Design: the reduced chain (:mod:`hexo_drake.models.reduced`) linearised about the reference standing posture
(A, B of x = (s − s_ref, ṡ), u = the chain joint torques beyond gravity's) with a nominal user in the loop,
A_u = A − B K_u (K_u: the postural law of :mod:`hexo_drake.control.postural` in chain coordinates, delay left
out: the device assumes a person who holds itself up with the nominal postural gains — in the study these
are the same gains the simulated user runs, so the device's model of the user is better than a real
device's would be; it never sees the user's activations, strength or torques at run time); Drake's ``LinearQuadraticRegulator(A_u, B_a, Q, R)`` for the assisted joints' columns B_a, with
Bryson's weights Q = diag(1/Δs², 1/Δṡ²), R = I/u_max² (u_max the two legs' torque limit); then

    τ_exo (per leg) = sat_{±τ_max}( lag( −½ Eᵀ K (x̂ − x_ref) ) ),

x̂ the UKF's (ŝ, ṡ̂) (:mod:`hexo_drake.control.estimation`), E the legs-to-chain sum, lag a first-order
command filter. The regulator holds the posture the device was switched on at and adds no steady torque
(the device carries nothing at the reference posture: the human holds itself and the device's weight as
without assistance), only feedback.

What the feet can carry (the assisted ≥ unassisted argument). The device estimates the centre of pressure
from its own model and sensors: the UKF's τ̂_h,ankle (the human's ankle torque, both legs) plus its own
command give the total ankle moment the feet must carry, and quasi-statically x_COP ≈ −(τ̂_h + 2 τ_exo)/(m g)
(m the chain's mass, human and device). Each leg's ankle command is clamped to

    τ_exo ∈ [min(0, (−c m g x_toe − τ̂_h)/2), max(0, (−c m g x_heel − τ̂_h)/2)]  (∩ ±τ_max),

so (i) the device never moves the estimated COP beyond the fraction c (``cop_margin``) of the foot: it cannot
be the cause of the foot rotating off its heel or toe, the failure by which the assisted strong user did
worse than the unassisted one (its torque added to a user already at the foot's edge); and (ii) zero is
always allowed, so where the user alone loads the foot beyond c the device falls back to passive, the
unassisted case, or to pulling the COP back. Within that range the command is the LQR's, which lowers the
nominal closed loop's sway cost. The person's side closes the argument: its own foot-edge limit counts the
device's ankle torque (:class:`hexo_drake.control.postural.FootEdgeLimit`: it feels the centre of pressure,
whoever moves it), so at the foot's edge the device's torque replaces the person's instead of adding to it, and
acts earlier (20 ms from sensing against the person's 120 ms). This is an argument for the foot-rotation failure only, not a proof of
assisted ≥ unassisted for every trial (the estimate has errors, the other constraints are the user's):
``tests/test_balance.py`` checks it on cells at every strength.

Defaults assist the ankles only, with low gains and a 30 ms command lag. Higher gains, or knee and hip
assistance, drive the exoskeleton links against their compliant cuffs (≈ 400 N·m/rad of rotational
stiffness, a 5-10 Hz mode that the 20 ms sensing-to-torque latency destabilises): the torques chatter at
the limits and the device then throws the user off balance (tests/test_balance.py keeps the defaults clean).
All of it is Drake primitives (AffineSystem → LinearSystem → a clamp to the estimate-dependent range built
of Saturations: clamp(u, lo, hi) = lo + max(u − lo, 0) − max(u − hi, 0) for lo ≤ hi).
"""

import dataclasses

import numpy as np
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import AffineSystem, LinearSystem, Multiplexer, Saturation

from hexo_drake.control.estimation import STATE_SIZE, legs_to_chain
from hexo_drake.errors import HexoInputError
from hexo_drake.models.reduced import CHAIN_JOINTS, SagittalChain
from hexo_drake.models.seated_knee import STANDARD_GRAVITY
from hexo_drake.mtg import JOINTS


@dataclasses.dataclass(frozen=True)
class AssistanceParameters:
    """ASSUMED (set on the study's translations, module doc): Bryson's scales 0.3 rad and 1 rad/s (the sway
    at which the device should be at its torque limit: near the feet-in-place limit), the ankles assisted,
    a 30 ms command lag (≈ 5 Hz: below the cuff modes) at the plant's 5 ms step. ``cop_margin`` 0.85:
    ASSUMED, the estimated COP kept within 85 % of the heel-to-ankle and ankle-to-toe lengths (module doc):
    inside the user's own physical edge by the UKF's human-torque error (≈ 5-10 N·m of the ≈ 130 N·m the foot
    carries, tests/test_estimation.py). ``range_time_constant_s`` 0.1: ASSUMED, the range follows τ̂_h
    through a first-order lag, below the sway loop's ≈ 1 Hz and above the estimate's transients during a
    platform's acceleration (unmodelled by the chain: τ̂_h jumps, and an unfiltered range chatters)."""

    angle_scale_rad: float = 0.3
    rate_scale_rad_per_s: float = 1.0
    assisted_joints: list[str] = dataclasses.field(default_factory=lambda: ["ankle"])
    command_time_constant_s: float = 0.03
    update_period_s: float = 0.005
    cop_margin: float = 0.85
    range_time_constant_s: float = 0.1

    def __post_init__(self):
        if not 0 < self.cop_margin <= 1:
            raise HexoInputError(f"assistance: cop_margin must be in (0, 1], got {self.cop_margin}")
        if min(self.angle_scale_rad, self.rate_scale_rad_per_s, self.command_time_constant_s,
               self.update_period_s) <= 0:
            raise HexoInputError("assistance: angle_scale_rad, rate_scale_rad_per_s, command_time_constant_s and "
                                 "update_period_s must be > 0")
        if not self.assisted_joints or any(j not in CHAIN_JOINTS for j in self.assisted_joints):
            raise HexoInputError(f"assistance: assisted_joints must be a non-empty list of {list(CHAIN_JOINTS)}, "
                                 f"got {self.assisted_joints}")


def lqr_gain(chain: SagittalChain, s_ref: np.ndarray, torque_limit_Nm: float, user_gain: np.ndarray,
             parameters: AssistanceParameters = AssistanceParameters()) -> np.ndarray:
    """K (3 × 6): chain torques u = −K x for x = (s − s_ref, ṡ), zero rows for the joints not assisted
    (module doc); ``user_gain`` is K_u (3 × 6)."""
    if not torque_limit_Nm > 0:
        raise HexoInputError(f"assistance: torque_limit_Nm must be > 0, got {torque_limit_Nm}")
    A, B = chain.linearize(s_ref)
    columns = [CHAIN_JOINTS.index(j) for j in parameters.assisted_joints]
    Q = np.diag(np.r_[np.full(3, parameters.angle_scale_rad ** -2.0),
                      np.full(3, parameters.rate_scale_rad_per_s ** -2.0)])
    R = np.eye(len(columns)) / (2 * torque_limit_Nm) ** 2
    K_assisted, _ = LinearQuadraticRegulator(A - B @ user_gain, B[:, columns], Q, R)
    K = np.zeros((3, 6))
    K[columns] = K_assisted
    return K


_HUMAN_ANKLE_TORQUE = 6
"""Index of τ̂_h,ankle (both legs) in the UKF's state (:mod:`hexo_drake.control.estimation`)."""


def _gain(D: np.ndarray) -> AffineSystem:
    """A stateless y = D u."""
    return AffineSystem(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros(0), np.zeros((D.shape[0], 0)), D,
                        np.zeros(D.shape[0]))


def assistance_controller(chain: SagittalChain, s_ref: np.ndarray, torque_limit_Nm: float, user_gain: np.ndarray,
                          parameters: AssistanceParameters = AssistanceParameters()) -> Diagram:
    """Input ``estimate`` (the UKF's 10), output ``exo_command`` (6 joint torques, N·m, order
    :data:`hexo_drake.mtg.JOINTS`, within ±``torque_limit_Nm`` and the range the feet can carry, module doc)."""
    s_ref = np.asarray(s_ref, float)
    K = lqr_gain(chain, s_ref, torque_limit_Nm, user_gain, parameters)
    legs = legs_to_chain().T / 2
    select = np.zeros((6, STATE_SIZE))
    select[:, :6] = np.eye(6)
    n = legs.shape[0]
    alpha = np.exp(-parameters.update_period_s / parameters.command_time_constant_s)
    builder = DiagramBuilder()
    feedback = builder.AddNamedSystem("lqr", AffineSystem(np.zeros((0, 0)), np.zeros((0, STATE_SIZE)), np.zeros(0),
                                                          np.zeros((n, 0)), -legs @ K @ select,
                                                          legs @ K @ np.r_[s_ref, np.zeros(3)]))
    lag = builder.AddNamedSystem("command_lag", LinearSystem(alpha * np.eye(n), (1 - alpha) * np.eye(n), np.eye(n),
                                                             np.zeros((n, n)), parameters.update_period_s))
    limit = builder.AddNamedSystem("torque_limit", Saturation(np.full(n, -torque_limit_Nm),
                                                              np.full(n, torque_limit_Nm)))
    # the range the feet can carry (module doc), from the estimate: rows lo then hi, per leg and joint
    weight = chain.total_mass_kg * STANDARD_GRAVITY * parameters.cop_margin
    D, y0 = np.zeros((2 * n, STATE_SIZE)), np.r_[np.full(n, -torque_limit_Nm), np.full(n, torque_limit_Nm)]
    for side in ("r", "l"):
        ankle = JOINTS.index(f"ankle_{side}")
        D[ankle, _HUMAN_ANKLE_TORQUE] = D[n + ankle, _HUMAN_ANKLE_TORQUE] = -0.5
        y0[ankle], y0[n + ankle] = -weight * chain.toe_x_m / 2, -weight * chain.heel_x_m / 2
    raw = builder.AddNamedSystem("cop_range", AffineSystem(np.zeros((0, 0)), np.zeros((0, STATE_SIZE)), np.zeros(0),
                                                           np.zeros((2 * n, 0)), D, y0))
    bounds = builder.AddNamedSystem("cop_range_bounds", Saturation(np.r_[np.full(n, -torque_limit_Nm), np.zeros(n)],
                                                                   np.r_[np.zeros(n), np.full(n, torque_limit_Nm)]))
    both = builder.AddNamedSystem("command_and_range", Multiplexer([n, 2 * n]))
    I, Z = np.eye(n), np.zeros((n, n))
    excess = builder.AddNamedSystem("range_excess", _gain(np.block([[I, -I, Z], [I, Z, -I]])))  # u − lo, u − hi
    relu = builder.AddNamedSystem("range_relu", Saturation(np.zeros(2 * n), np.full(2 * n, np.inf)))
    parts = builder.AddNamedSystem("range_and_excess", Multiplexer([2 * n, 2 * n]))
    clamp = builder.AddNamedSystem("cop_limit", _gain(np.block([[I, Z, I, -I]])))  # lo + (u − lo)⁺ − (u − hi)⁺
    builder.Connect(feedback.get_output_port(), lag.get_input_port())
    builder.Connect(lag.get_output_port(), limit.get_input_port())
    beta = np.exp(-parameters.update_period_s / parameters.range_time_constant_s)
    smooth = builder.AddNamedSystem("cop_range_lag", LinearSystem(beta * np.eye(2 * n), (1 - beta) * np.eye(2 * n),
                                                                  np.eye(2 * n), np.zeros((2 * n, 2 * n)),
                                                                  parameters.update_period_s))
    builder.Connect(raw.get_output_port(), smooth.get_input_port())
    builder.Connect(smooth.get_output_port(), bounds.get_input_port())
    builder.Connect(limit.get_output_port(), both.get_input_port(0))
    builder.Connect(bounds.get_output_port(), both.get_input_port(1))
    builder.Connect(both.get_output_port(), excess.get_input_port())
    builder.Connect(excess.get_output_port(), relu.get_input_port())
    builder.Connect(bounds.get_output_port(), parts.get_input_port(0))
    builder.Connect(relu.get_output_port(), parts.get_input_port(1))
    builder.Connect(parts.get_output_port(), clamp.get_input_port())
    builder.ExportInput(feedback.get_input_port(), "estimate")
    builder.ConnectInput("estimate", raw.get_input_port())
    builder.ExportOutput(clamp.get_output_port(), "exo_command")
    diagram = builder.Build()
    diagram.set_name("assistance")
    return diagram
