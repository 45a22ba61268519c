"""Results as OpenSim storage files (``.mot`` / ``.sto``), beside the parquet tables, read by OpenSim's
own readers (``opensim.TimeSeriesTable``, ``opensim.Storage``) and by :func:`~hexo_drake.io.kinematics.read_opensim_table`.

One writer, :func:`write_storage`: the header OpenSim's STO adapter needs (a name line, ``version=1``,
``nRows``, ``nColumns``, ``inDegrees``, ``endheader``), a ``time`` column (s), tab-separated columns
(a missing value, such as a diverged forward simulation's, as ``NaN``: ``TimeSeriesTable`` reads it,
the older ``opensim.Storage`` stops reading at it),
written atomically (:func:`hexo_drake.io.results.write_text`). The knee files convert hexo's convention
(:mod:`hexo_drake.models.seated_knee`: θ flexion positive, torques positive in flexion) at this edge:

- coordinates (``.mot``, degrees): ``knee_angle_r`` = −θ (OpenSim's gait2392 sign, flexion negative);
  other angles of the same knee (the reference, each forward simulation) as ``knee_angle_r_<what>``;
- generalized forces (``.sto``, N·m): ``knee_angle_r_moment`` = −τ (OpenSim's ID tool name and sign,
  :func:`hexo_drake.dynamics.gait_id.id_columns`: positive in the coordinate's positive direction,
  extension), others as ``knee_angle_r_moment_<what>``;
- muscle activations (``.sto``, 0-1) and forces (``.sto``, N): a column per gait2392 muscle name, as
  OpenSim's StaticOptimization writes them;
- the whole body's sagittal joints (:func:`write_sagittal_frame`): hexo's ``hip_r``, ``knee_r``, ``ankle_r`` (…``_l``)
  as OpenSim's ``hip_flexion_r``, ``knee_angle_r``, ``ankle_angle_r``, with the same signs
  (:mod:`hexo_drake.models.whole_body`: hip flexion, knee extension, ankle dorsiflexion positive, as in gait2392);
- ground reactions (``.mot``, OpenSim's external-loads layout, :func:`write_ground_reactions`):
  ``ground_force_v[xyz]`` (N), ``ground_force_p[xyz]`` (m), ``ground_torque_[xyz]`` (N·m) for the right
  foot, the same with a ``1_`` prefix for the left (the names the ExternalLoads file of
  :func:`hexo_drake.dynamics.gait_id.gait_inverse_dynamics` expects by default).
"""

from pathlib import Path

import numpy as np
import pandas as pd

from hexo_drake.errors import HexoInputError

KNEE_COORDINATE = "knee_angle_r"
KNEE_MOMENT = f"{KNEE_COORDINATE}_moment"
GROUND_REACTION_SUFFIXES = ("force_vx", "force_vy", "force_vz", "force_px", "force_py", "force_pz",
                            "torque_x", "torque_y", "torque_z")
FOOT_PREFIX = {"right": "ground_", "left": "1_ground_"}
SAGITTAL_COORDINATE = {"hip": "hip_flexion", "knee": "knee_angle", "ankle": "ankle_angle"}
"""hexo's whole-body joint → OpenSim's coordinate (``<joint>_<side>`` → ``<coordinate>_<side>``; same signs)."""


def write_storage(path: str | Path, time_s, columns: dict, *, name: str = "hexo", in_degrees: bool = False) -> Path:
    """An OpenSim storage file (``.sto`` or ``.mot``) of ``columns`` (name → samples) over ``time_s``;
    ``in_degrees``: what the header says of its angles. Names must be unique and free of blanks. Values are
    written with 17 significant digits, so a double reads back exactly."""
    from hexo_drake.io.results import write_text

    path = Path(path)
    if path.suffix.lower() not in (".sto", ".mot"):
        raise HexoInputError(f"{path}: an OpenSim file must end in .sto or .mot")
    table = pd.DataFrame({"time": np.asarray(time_s, float), **{k: np.asarray(v, float) for k, v in columns.items()}})
    bad = [c for c in table.columns if not c or any(ch.isspace() for ch in c)]
    if bad or len(set(table.columns)) != len(table.columns):
        raise ValueError(f"OpenSim column names must be unique and without blanks: {list(table.columns)}")
    header = (f"{name}\nversion=1\nnRows={len(table)}\nnColumns={len(table.columns)}\n"
              f"inDegrees={'yes' if in_degrees else 'no'}\nendheader\n")
    write_text(path, header + table.to_csv(sep="\t", index=False, lineterminator="\n", float_format="%.17g",
                                           na_rep="NaN"))
    return path


def _variants(base: str, values: dict) -> dict:
    """``{"": a, "fd": b}`` → ``{base: a, base_fd: b}``."""
    return {f"{base}_{k}" if k else base: v for k, v in values.items()}


def write_knee_coordinates(path, time_s, flexion_deg: dict) -> Path:
    """``flexion_deg``: label → hexo's θ (deg, flexion positive); label "" is ``knee_angle_r`` itself."""
    return write_storage(path, time_s, _variants(KNEE_COORDINATE, {k: -np.asarray(v, float)
                                                                   for k, v in flexion_deg.items()}),
                         name="Coordinates", in_degrees=True)


def write_knee_moments(path, time_s, flexion_Nm: dict) -> Path:
    """``flexion_Nm``: label → knee torque (N·m, flexion positive); label "" is ``knee_angle_r_moment``."""
    return write_storage(path, time_s, _variants(KNEE_MOMENT, {k: -np.asarray(v, float)
                                                               for k, v in flexion_Nm.items()}),
                         name="Inverse Dynamics Generalized Forces")


def write_muscle_table(path, time_s, values: dict, what: str) -> Path:
    """A column per muscle (gait2392 names); ``what``: "activation" (0-1) or "force" (N)."""
    if what not in ("activation", "force"):
        raise ValueError(f"what must be 'activation' or 'force', got {what!r}")
    return write_storage(path, time_s, values, name=f"Static Optimization muscle {what}s")


def write_ground_reactions(path, time_s, feet: dict) -> Path:
    """``feet``: "right" / "left" → {suffix of :data:`GROUND_REACTION_SUFFIXES` → samples} (forces N,
    points m, torques N·m, ground frame); missing entries are written as zeros."""
    n = len(np.asarray(time_s))
    columns = {}
    for foot, values in feet.items():
        unknown = set(values) - set(GROUND_REACTION_SUFFIXES)
        if foot not in FOOT_PREFIX or unknown:
            raise ValueError(f"feet: expected right/left with {GROUND_REACTION_SUFFIXES}, got {foot!r} {sorted(unknown)}")
        for suffix in GROUND_REACTION_SUFFIXES:
            columns[FOOT_PREFIX[foot] + suffix] = values.get(suffix, np.zeros(n))
    return write_storage(path, time_s, columns, name="ground reactions")


def write_knee_frame(out: Path, stem: str, frame: pd.DataFrame, *, angle: str, angles: dict, moments: dict,
                     activations: dict | None = None, forces: dict | None = None) -> list[Path]:
    """A study's knee time series ``frame`` (``time_s``, hexo's columns) as OpenSim files
    ``<stem>_coordinates.mot``, ``<stem>_generalized_forces.sto`` and, if given, ``<stem>_activations.sto``
    and ``<stem>_muscle_forces.sto`` in ``out``. ``angle``: the column that is ``knee_angle_r``;
    ``angles``, ``moments``: label → column (flexion-positive deg / N·m; label "" is the unsuffixed
    column); ``activations``, ``forces``: muscle → column."""
    out, time = Path(out), frame["time_s"].to_numpy()
    written = [write_knee_coordinates(out / f"{stem}_coordinates.mot", time,
                                      {"": frame[angle], **{k: frame[c] for k, c in angles.items()}}),
               write_knee_moments(out / f"{stem}_generalized_forces.sto", time,
                                  {k: frame[c] for k, c in moments.items()})]
    if activations:
        written.append(write_muscle_table(out / f"{stem}_activations.sto", time,
                                          {m: frame[c] for m, c in activations.items()}, "activation"))
    if forces:
        written.append(write_muscle_table(out / f"{stem}_muscle_forces.sto", time,
                                          {m: frame[c] for m, c in forces.items()}, "force"))
    return written


def opensim_coordinate(joint: str) -> str:
    """``"knee_r"`` → ``"knee_angle_r"`` (:data:`SAGITTAL_COORDINATE`)."""
    name, _, side = joint.rpartition("_")
    if name not in SAGITTAL_COORDINATE or side not in ("r", "l"):
        raise ValueError(f"{joint!r} is not a whole-body joint <hip|knee|ankle>_<r|l>")
    return f"{SAGITTAL_COORDINATE[name]}_{side}"


def write_sagittal_frame(out: Path, stem: str, time_s, angles_deg: dict, moments_Nm: dict, vertical_grf_N: dict
                         ) -> list[Path]:
    """A whole-body trial as OpenSim files in ``out``: ``<stem>_coordinates.mot`` (the joints' angles, deg),
    ``<stem>_generalized_forces.sto`` (the human's joint moments, ``<coordinate>_moment``, N·m) and
    ``<stem>_ground_reactions.mot`` (each foot's vertical force as ``force_vy``, N; OpenSim's ground y is up);
    keys are hexo's joints (``hip_r``…) and feet (``right``, ``left``)."""
    out = Path(out)
    return [write_storage(out / f"{stem}_coordinates.mot", time_s,
                          {opensim_coordinate(j): v for j, v in angles_deg.items()}, name="Coordinates", in_degrees=True),
            write_storage(out / f"{stem}_generalized_forces.sto", time_s,
                          {f"{opensim_coordinate(j)}_moment": v for j, v in moments_Nm.items()},
                          name="Inverse Dynamics Generalized Forces"),
            write_ground_reactions(out / f"{stem}_ground_reactions.mot", time_s,
                                   {foot: {"force_vy": v} for foot, v in vertical_grf_N.items()})]
