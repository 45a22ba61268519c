"""Figures of the studies (matplotlib; the backend is the caller's: Agg on a machine without a display,
inline in a notebook).

Each method of the EMG-driven knee study has one colour and line style in every figure
(:data:`METHOD_STYLE`), and legends sit outside the data."""

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

METHOD_STYLE = {
    "true": dict(color="k", lw=0.9, ls="-", label="true muscle torque"),
    "measured": dict(color="tab:blue", lw=1.4, ls="-", label="θ_R performed"),
    "orthosis": dict(color="tab:green", lw=1.0, ls="-", label="τ_R orthosis"),
    "id": dict(color="tab:red", lw=0.8, ls="-", label="ID"),
    "emg": dict(color="tab:purple", lw=1.0, ls=":", label="EMG-driven, uncalibrated"),
    "emg_calibrated": dict(color="tab:orange", lw=1.2, ls="--", label="EMG-driven, calibrated"),
    "emg_assisted": dict(color="tab:cyan", lw=2.0, ls="-.", label="EMG-assisted (calibrated + solved)"),
}
"""Colour, line style and label of each torque source / forward simulation."""


def _legend_outside(ax) -> None:
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def knee_phase_figure(frame: pd.DataFrame, phase: str):
    """Angles (reference, performed, forward simulation, error) and torques of one knee phase
    (seed Figs. 4–6 in one page)."""
    fig, (angles, error, torques) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    t = frame["time_s"]
    angles.plot(t, frame["theta_ref_deg"], "k--", label="θ_d (subject reference)")
    angles.plot(t, frame["theta_orthosis_ref_deg"], ":", color="tab:gray", label="orthosis reference")
    angles.plot(t, frame["theta_measured_deg"], color="tab:blue", label="θ_R performed (encoder)")
    angles.plot(t, frame["theta_fd_deg"], color="tab:orange", label="θ̂ forward simulation (τ_ID)")
    angles.set_ylabel("knee flexion (deg)")
    _legend_outside(angles)
    angles.set_title(f"Phase {phase}")
    error.plot(t, frame["theta_fd_deg"] - frame["theta_measured_deg"], color="tab:orange", label="θ̂ − θ_R")
    error.plot(t, frame["theta_measured_deg"] - frame["theta_ref_deg"], color="tab:blue", label="θ_R − θ_d")
    error.set_ylabel("angle error (deg)")
    _legend_outside(error)
    torques.plot(t, frame["tau_orthosis_measured_Nm"], color="tab:green", label="τ_R orthosis")
    torques.plot(t, frame["tau_human_true_Nm"], color="k", lw=0.8, label="τ_H true (virtual subject)")
    torques.plot(t, frame["tau_id_Nm"], color="tab:red", lw=0.8, label="τ_ID inverse dynamics")
    torques.set_ylabel("knee torque (N·m, flexion +)")
    torques.set_xlabel("time (s)")
    _legend_outside(torques)
    fig.tight_layout()
    return fig


MUSCLE_LABELS = {"semiten_r": "SM (semitendinosus)", "bifemlh_r": "BF", "vas_lat_r": "VL", "vas_med_r": "VM",
                 "rect_fem_r": "RF"}


def _per_phase(frame: pd.DataFrame, row_height_in: float, draw):
    """One panel per phase of ``frame`` (in order of appearance), ``draw(ax, part, phase)`` on each."""
    phases = list(dict.fromkeys(frame.phase))
    fig, axes = plt.subplots(len(phases), 1, figsize=(8, row_height_in * len(phases)), sharex=True, squeeze=False)
    for ax, phase in zip(axes[:, 0], phases):
        draw(ax, frame[frame.phase == phase], phase)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def emg_activation_figure(frame: pd.DataFrame):
    """Seed Fig. 3: muscle activations from EMG in Phase I (a) and Phase II (b)."""

    def draw(ax, part, phase):
        for muscle, label in MUSCLE_LABELS.items():
            ax.plot(part.time_s, part[f"activation_{muscle}"], label=label)
        ax.set_ylabel("activation")
        ax.set_title(f"Phase {phase}: activations from EMG (Eq. 3 + dynamics)")
        _legend_outside(ax)

    return _per_phase(frame, 3.2, draw)


def emg_torque_figure(frame: pd.DataFrame):
    """Seed Fig. 4: orthosis torque τ_R, human torque by inverse dynamics τ_ID and from EMG τ_EMG
    (uncalibrated, as the seed; calibrated; EMG-assisted), with the virtual subject's true muscle torque."""

    def draw(ax, part, phase):
        ax.plot(part.time_s, part.tau_orthosis_measured_Nm, **METHOD_STYLE["orthosis"])
        for method in ("emg", "emg_calibrated", "emg_assisted", "id"):  # τ_ID drawn over the one that tracks it
            style = dict(METHOD_STYLE[method], label="τ_" + METHOD_STYLE[method]["label"])
            ax.plot(part.time_s, part[f"tau_{method}_Nm"], **style)
        ax.plot(part.time_s, part.tau_true_Nm, **METHOD_STYLE["true"])
        ax.set_ylabel("knee torque (N·m, flexion +)")
        ax.set_title(f"Phase {phase}")
        _legend_outside(ax)

    return _per_phase(frame, 3.4, draw)


def emg_angle_figure(frame: pd.DataFrame, phase: str):
    """Seed Figs. 5 (Phase I) and 6 (Phase II): the forward simulations' knee angle against the
    performed one (a) and their errors (b)."""
    part = frame[frame.phase == phase]
    fig, (angle, error) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    angle.plot(part.time_s, part.theta_ref_deg, color="0.5", ls="--", lw=0.8, label="θ_d reference")
    angle.plot(part.time_s, part.theta_measured_deg, **METHOD_STYLE["measured"])
    for method in ("id", "emg", "emg_calibrated", "emg_assisted"):
        column = f"theta_fd_{method}_deg"
        style = METHOD_STYLE[method]
        angle.plot(part.time_s, part[column], **dict(style, label=f"θ̂ {style['label']}"))
        error.plot(part.time_s, part[column] - part.theta_measured_deg, **dict(style, label=f"θ̂ {style['label']} − θ_R"))
    angle.set_ylabel("knee flexion (deg)")
    angle.set_title(f"Phase {phase}: forward simulations driven by τ_ID and τ_EMG")
    _legend_outside(angle)
    error.set_ylabel("error (deg)")
    error.set_xlabel("time (s)")
    _legend_outside(error)
    fig.tight_layout()
    return fig


def uci_figure(table: pd.DataFrame, metrics: dict, example: str | None = None):
    """The UCI real-EMG study (:mod:`hexo_drake.studies.uci`): R² of τ_EMG against τ_ID per recording,
    uncalibrated and calibrated on other subjects (symmetric-log axis: R² spans from ~1 to far below 0);
    then one recording's torques and forward-simulated angles (default ``example``: the recording of
    median calibrated R², neither the best nor the worst)."""
    recordings = metrics["recordings"]
    names = list(recordings)
    r2 = {key: [recordings[n][key]["r2"] for n in names]
          for key in ("tau_emg_vs_id_Nm", "tau_emg_calibrated_vs_id_Nm")}
    if example is None:
        calibrated = r2["tau_emg_calibrated_vs_id_Nm"]
        example = names[sorted(range(len(names)), key=calibrated.__getitem__)[len(names) // 2]]
    fig, (bars, torques, angles) = plt.subplots(3, 1, figsize=(9, 10))
    x = range(len(names))
    bars.bar([i - 0.2 for i in x], r2["tau_emg_vs_id_Nm"], 0.4, color="tab:gray", label="uncalibrated")
    bars.bar([i + 0.2 for i in x], r2["tau_emg_calibrated_vs_id_Nm"], 0.4, color="tab:purple",
             label="calibrated (held-out subjects)")
    bars.axhline(0.0, color="k", lw=0.6)
    bars.set_yscale("symlog", linthresh=1.0)
    bars.set_xticks(list(x), names, fontsize=8)
    bars.set_ylabel("R² of τ_EMG vs τ_ID")
    bars.set_title("UCI seated recordings: EMG-driven torque against inverse dynamics (metrics.json: folds)")
    bars.legend(fontsize=8, loc="lower right")
    part = table[table.recording == example]
    torques.plot(part.time_s, part.tau_id_Nm, color="tab:red", label="τ_ID (measured angle)")
    torques.plot(part.time_s, part.tau_emg_Nm, color="tab:gray", lw=0.8, label="τ_EMG uncalibrated")
    torques.plot(part.time_s, part.tau_emg_calibrated_Nm, color="tab:purple", label="τ_EMG calibrated")
    torques.set_ylabel("knee torque (N·m, flexion +)")
    torques.set_title(f"{example} ({recordings[example]['fold']})")
    _legend_outside(torques)
    angles.plot(part.time_s, part.theta_measured_deg, color="tab:blue", label="θ measured")
    for method, color, label in (("id", "tab:red", "θ̂ (τ_ID)"), ("emg", "tab:gray", "θ̂ (τ_EMG)"),
                                 ("emg_calibrated", "tab:purple", "θ̂ (τ_EMG calibrated)")):
        angles.plot(part.time_s, part[f"theta_fd_{method}_deg"], color=color, ls="--", label=label)
    angles.set_ylabel("knee flexion (deg)")
    angles.set_xlabel("time (s)")
    _legend_outside(angles)
    fig.tight_layout()
    return fig


BALANCE_STYLE = {
    "com_assisted": dict(color="tab:blue", lw=1.6, ls="-", label="COM, with assistance"),
    "cop_assisted": dict(color="tab:orange", lw=0.9, ls="-", label="COP, with assistance"),
    "com_unassisted": dict(color="tab:red", lw=1.4, ls="--", label="COM, without assistance"),
    "cop_unassisted": dict(color="tab:gray", lw=0.9, ls=":", label="COP, without assistance"),
}
"""Colour, line style and label of each curve of the balance figures (one per quantity and case)."""


def _perturbation_text(trial: pd.DataFrame) -> str:
    kind = trial.kind.iloc[0]
    column = next(c for c in trial.columns if c.startswith("size_"))
    size = float(trial[column].iloc[0])
    what, direction = kind.split("_")
    text = {"translation": f"{100 * size:g} cm {direction} platform translation",
            "push": f"{size:g} N·s {direction} pelvis push",
            "lean": f"{math.degrees(size):.3g}° {direction} lean released"}[what]
    return f"{text} at t = {trial.perturbation_onset_s.iloc[0]:g} s"


def balance_com_cop_figure(frame: pd.DataFrame, trials: list[str], references: list[str] | None = None):
    """Anteroposterior COM and COP inside the support polygon, relative to the support surface (seed
    human_exoskeleton_multibody_balance Fig. 1 C-D): one lettered panel per trial of ``frame.trial`` (the balance
    study's recorded time series), with the same panel's ``references`` (same length, optional; e.g. the
    unassisted trials) drawn in their own styles (:data:`BALANCE_STYLE`). The perturbation's onset is marked and
    its span shaded, its size and kind named; a fall is marked where the study stopped the trial and its curve
    drawn whole (the axes hold every sample); one legend beside the panels."""
    references = references or [None] * len(trials)
    fig, axes = plt.subplots(1, len(trials), figsize=(4.2 * len(trials) + 1.8, 4.0), sharey=True, squeeze=False)
    values = []
    for letter, ax, name, reference in zip("ABCDEFGH", axes[0], trials, references):
        trial = frame[frame.trial == name]
        onset, end = float(trial.perturbation_onset_s.iloc[0]), float(trial.perturbation_end_s.iloc[0])
        ax.axvspan(onset, max(end, onset + 0.02), color="0.85", lw=0, label="perturbation")
        ax.axvline(onset, color="k", lw=0.6, ls="-.", label="perturbation onset")
        t, surface = trial.time_s, trial.platform_x_m
        ax.fill_between(t, 100 * (trial.heel_x_m - surface), 100 * (trial.toe_x_m - surface), color="0.94",
                        lw=0, label="support polygon (heel to toe)", zorder=0)
        parts = [(trial, "assisted" if trial.assisted.iloc[0] else "unassisted")]
        if reference is not None and (frame.trial == reference).any():
            other = frame[frame.trial == reference]
            parts.append((other, "assisted" if other.assisted.iloc[0] else "unassisted"))
        for part, case in parts:
            cop = 100 * (part.cop_x_m - part.platform_x_m)
            com = 100 * (part.com_x_m - part.platform_x_m)
            ax.plot(part.time_s, cop, **BALANCE_STYLE[f"cop_{case}"])
            ax.plot(part.time_s, com, **BALANCE_STYLE[f"com_{case}"])
            values += [cop.to_numpy(), com.to_numpy(), 100 * (part.heel_x_m - part.platform_x_m).to_numpy(),
                       100 * (part.toe_x_m - part.platform_x_m).to_numpy()]
            if not part.recovered.iloc[0]:
                ax.plot(part.time_s.iloc[-1], com.iloc[-1], "x", color=BALANCE_STYLE[f"com_{case}"]["color"], ms=8,
                        mew=2, label="fall (trial stopped)")
                ax.annotate(f"fell, {part.time_s.iloc[-1]:.2f} s", (part.time_s.iloc[-1], com.iloc[-1]),
                            textcoords="offset points", xytext=(6, -4), fontsize=8,
                            color=BALANCE_STYLE[f"com_{case}"]["color"])
        strength = trial.strength_factor.iloc[0]
        ax.set_title(f"{100 * strength:.0f} % strength", fontsize=10)
        ax.text(-0.02, 1.02, letter, transform=ax.transAxes, fontsize=13, fontweight="bold", ha="right", va="bottom")
        ax.set_xlabel("time (s)")
        ax.ticklabel_format(useOffset=False, axis="both")
    every = np.concatenate(values)
    every = every[np.isfinite(every)]
    low, high = every.min(), every.max()
    axes[0][0].set_ylim(low - 0.05 * (high - low), high + 0.05 * (high - low))
    axes[0][0].set_ylabel("anteroposterior position on the\nsupport surface (cm, forward +)")
    fig.suptitle(_perturbation_text(frame[frame.trial == trials[0]]), fontsize=10)
    handles = {}
    for ax in axes[0]:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    fig.tight_layout()
    fig.legend(handles.values(), handles.keys(), fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5),
               frameon=False)
    return fig
