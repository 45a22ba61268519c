"""Gait-phase-timed hip/knee assistance of the exoskeleton, driven by the device's own sensors: a foot switch
under each foot plate (the plate's vertical ground force above a threshold) marks heel strikes — a closure that
lasts ``debounce_s``, dated to when it closed (a brief touch of the swing foot, a scuff, is not one); the gait
phase of each leg is the time since its last heel strike over its last stride time; the command is a sum of
raised-cosine torque bumps over the phase.

The default profile (ASSUMED, no datasheet or protocol at hand): hip extension in early stance (0-30 % of the
cycle, −10 N·m), hip flexion around toe-off (45-70 %, +10 N·m) and knee extension over loading response
(0-20 %, +8 N·m) — the sign and timing of the walking human's own moments in those phases (hip extension, hip
flexion at push-off, knee extension in loading; Winter 2009, Biomechanics and Motor Control of Human Movement,
ch. 5, gait moment profiles), peaks under a third of the actuators' ±35 N·m. Joint signs: the whole body's
(hip > 0 flexion, knee > 0 extension).
"""

import dataclasses

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import BasicVector, LeafSystem

from hexo_drake.errors import HexoInputError

JOINTS = ("hip", "knee")
SIDES = ("r", "l")


@dataclasses.dataclass(frozen=True)
class AssistanceBump:
    """A torque ``peak_Nm`` (whole-body joint signs) on ``joint`` of both legs, a raised cosine from ``start_pct``
    to ``end_pct`` of that leg's gait cycle."""

    joint: str
    start_pct: float
    end_pct: float
    peak_Nm: float

    def __post_init__(self):
        if self.joint not in JOINTS:
            raise HexoInputError(f"assistance bump: joint must be one of {list(JOINTS)}, got {self.joint!r}")
        if not 0 <= self.start_pct < self.end_pct <= 100:
            raise HexoInputError(f"assistance bump: need 0 <= start_pct < end_pct <= 100, got {self.start_pct}, "
                                 f"{self.end_pct}")


@dataclasses.dataclass(frozen=True)
class GaitAssistanceParameters:
    """The profile (module doc), the foot switch's threshold (ASSUMED 20 N, as the gait events of the GRF) and
    the stride time assumed until a leg has had two heel strikes (ASSUMED 1.1 s: walking at ≈ 1.2 m/s; Perry &
    Burnfield 2010, Gait Analysis, ch. 1), the debounce (ASSUMED 40 ms: longer than the swing foot's scuffs seen in
    the walking simulation, ≤ 32 ms, far shorter than a stance, ≥ 0.5 s). The phase stops at 100 % (no torque)
    until the next heel strike."""

    bumps: list[AssistanceBump] = dataclasses.field(default_factory=lambda: [
        AssistanceBump("hip", 0.0, 30.0, -10.0), AssistanceBump("hip", 45.0, 70.0, 10.0),
        AssistanceBump("knee", 0.0, 20.0, 8.0)])
    switch_threshold_N: float = 20.0
    initial_stride_s: float = 1.1
    debounce_s: float = 0.04

    def __post_init__(self):
        if not self.switch_threshold_N > 0 or not self.initial_stride_s > 0 or not self.debounce_s >= 0:
            raise HexoInputError("gait assistance: switch_threshold_N and initial_stride_s must be > 0, debounce_s "
                                 ">= 0")

    def check_limit(self, torque_limit_Nm: float) -> None:
        """Bad input when the profile asks a joint for more than the actuators' limit (overlapping bumps add)."""
        phase = np.linspace(0.0, 1.0, 1001)
        for joint in JOINTS:
            peak = np.abs(profile(self.bumps, joint, phase)).max()
            if peak > torque_limit_Nm:
                raise HexoInputError(f"gait assistance: the {joint} profile peaks at {peak:.4g} N·m, beyond the "
                                     f"actuators' limit of {torque_limit_Nm:g} N·m (actuators.torque_limit_Nm)")


def profile(bumps, joint: str, phase) -> np.ndarray:
    """The torque (N·m) of ``joint`` at gait phase ``phase`` (0-1, array)."""
    phase = np.asarray(phase, float)
    out = np.zeros_like(phase)
    for bump in bumps:
        if bump.joint != joint:
            continue
        a, b = bump.start_pct / 100, bump.end_pct / 100
        inside = (phase >= a) & (phase <= b)
        out += np.where(inside, bump.peak_Nm * 0.5 * (1 - np.cos(2 * np.pi * (phase - a) / (b - a))), 0.0)
    return out


class GaitPhaseAssistance(LeafSystem):
    """The device's gait-phase-timed assistance (module doc). Input ``contact_results`` (the plant's: the foot
    switches read the plates' ground force); discrete state per leg [last heel strike time, stride time, time the
    switch closed (NaN while open), closure counted (−1 before the first reading: a foot loaded then is in
    stance, not striking)], updated every ``period_s``; output ``command`` (6: the device's joint torques, order hip, knee,
    ankle right then left; ankle 0) and ``phase`` (2: each leg's gait phase, 0-1, NaN before its first heel
    strike)."""

    def __init__(self, parameters: GaitAssistanceParameters, plates: dict[str, int], ground: int, period_s: float):
        super().__init__()
        self._p, self._plates, self._ground = parameters, plates, ground
        self._contacts = self.DeclareAbstractInputPort("contact_results", Value(ContactResults()))
        initial = np.array([np.nan, parameters.initial_stride_s, np.nan, -1.0] * len(SIDES))  # −1: not yet read
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        # first reading after the first plant step: the plant's contact results are those of the step just taken
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, period_s, self._update)
        self.DeclareVectorOutputPort("command", 6, self._calc_command,
                                     prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("phase", 2, self._calc_phase,
                                     prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})

    def _loads(self, context) -> dict[str, float]:
        results = self._contacts.Eval(context)
        load = dict.fromkeys(SIDES, 0.0)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            if self._ground not in (a, b):
                continue
            for side, plate in self._plates.items():
                if plate == (b if a == self._ground else a):
                    load[side] += info.contact_force()[2] * (1.0 if a == self._ground else -1.0)
        return load

    def _update(self, context, state):
        x = context.get_discrete_state_vector().CopyToVector()
        t = context.get_time()
        for i, load in enumerate(self._loads(context).values()):
            leg = x[4 * i:4 * i + 4]  # a view: writes go to x
            if leg[3] < 0:  # the first reading: a foot already loaded did not strike now
                leg[2], leg[3] = (t, 1.0) if load > self._p.switch_threshold_N else (np.nan, 0.0)
                continue
            if not load > self._p.switch_threshold_N:
                leg[2], leg[3] = np.nan, 0.0
                continue
            if np.isnan(leg[2]):
                leg[2] = t
            if not leg[3] and t - leg[2] >= self._p.debounce_s - 1e-9:  # a heel strike, dated to the closure
                if np.isfinite(leg[0]):
                    leg[1] = leg[2] - leg[0]
                leg[0], leg[3] = leg[2], 1.0
        state.get_mutable_vector().SetFromVector(x)

    def _phases(self, context) -> np.ndarray:
        x = context.get_discrete_state_vector().CopyToVector()
        t = context.get_time()
        return np.array([min((t - x[4 * i]) / x[4 * i + 1], 1.0) for i in range(len(SIDES))])

    def _calc_phase(self, context, output: BasicVector):
        output.SetFromVector(self._phases(context))

    def _calc_command(self, context, output: BasicVector):
        command = np.zeros(6)
        for i, phase in enumerate(self._phases(context)):
            if np.isfinite(phase):
                command[3 * i] = profile(self._p.bumps, "hip", phase)
                command[3 * i + 1] = profile(self._p.bumps, "knee", phase)
        output.SetFromVector(command)
