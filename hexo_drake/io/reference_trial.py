"""A reference walking trial: inverse-kinematics coordinates and both feet's sagittal ground reactions, as
``scripts/derive_walking_trial.py`` writes them (``hexo_drake/data/walking_<name>.json``; shipped:
``subject01``, OpenSim's Gait10dof18musc example trial, CC BY 3.0, provenance in the file's ``source`` and
``processing``).

Frames and units as the file states them, converted here to SI: OpenSim's ground (x anterior, y up), angles
in rad (the file holds degrees), the coordinates in OpenSim's names and signs (``knee_angle_r`` negative in
flexion); per foot the ground's force on the foot (x, y; N) and the centre of pressure's x (m) on the plate
surface ``plate_surface_y_m``.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np

from hexo_drake.errors import HexoInputError

DATA_DIR = Path(__file__).resolve().parents[1] / "data"
SHIPPED_TRIALS = {"subject01": DATA_DIR / "walking_subject01.json"}
FEET = ("right", "left")
LINEAR_COORDINATES = ("pelvis_tx", "pelvis_ty")


@dataclasses.dataclass(frozen=True)
class FootReaction:
    force_N: np.ndarray
    """samples × 2: anterior and vertical component of the ground's force on the foot."""
    cop_x_m: np.ndarray


@dataclasses.dataclass(frozen=True)
class ReferenceTrial:
    name: str
    path: Path
    source: dict
    model: str
    """The imported OpenSim model the coordinates belong to (``hexo_drake.models.opensim_import.load_model``)."""
    time_s: np.ndarray
    coordinates: tuple[str, ...]
    q: np.ndarray
    """frames × coordinates, rad or m, OpenSim signs."""
    grf_time_s: np.ndarray
    plate_surface_y_m: float
    feet: dict[str, FootReaction]

    def coordinate(self, name: str) -> np.ndarray:
        return self.q[:, self.coordinates.index(name)]


def _array(path: Path, mapping: dict, field: str, length: int | None = None) -> np.ndarray:
    if not isinstance(mapping, dict) or field not in mapping:
        raise HexoInputError(f"{path}: missing field {field!r}")
    try:
        values = np.asarray(mapping[field], float)
    except (TypeError, ValueError):
        raise HexoInputError(f"{path}: field {field!r} must be a list of numbers") from None
    if values.ndim != 1 or not np.all(np.isfinite(values)) or (length is not None and values.size != length):
        expected = f"{length} finite numbers" if length is not None else "a list of finite numbers"
        raise HexoInputError(f"{path}: field {field!r} must be {expected}, got shape {values.shape}")
    return values


def _time(path: Path, mapping: dict, field: str) -> np.ndarray:
    time = _array(path, mapping, field)
    if time.size < 2 or np.any(np.diff(time) <= 0):
        raise HexoInputError(f"{path}: field {field!r} must increase strictly over at least 2 samples")
    return time


def load_reference_trial(trial: str | Path = "subject01") -> ReferenceTrial:
    """A shipped trial by name, or a trial file (module doc); bad content is one error naming the field."""
    path = SHIPPED_TRIALS.get(str(trial), Path(trial))
    try:
        data = json.loads(Path(path).read_text())
    except OSError as error:
        raise HexoInputError(f"reference trial {trial}: cannot read {path} ({error.strerror or error}); shipped: "
                             f"{sorted(SHIPPED_TRIALS)}") from None
    except json.JSONDecodeError as error:
        raise HexoInputError(f"{path}: not a JSON file ({error})") from None
    if not isinstance(data, dict):
        raise HexoInputError(f"{path}: expected a JSON object with fields ik, grf, model")
    for field in ("ik", "grf", "model"):
        if field not in data:
            raise HexoInputError(f"{path}: missing field {field!r}")
    ik, grf = data["ik"], data["grf"]
    time = _time(path, ik, "time_s")
    coordinates = ik.get("coordinates") if isinstance(ik, dict) else None
    if not isinstance(coordinates, dict) or not coordinates:
        raise HexoInputError(f"{path}: field 'ik.coordinates' must map coordinate names to lists of numbers")
    names = tuple(coordinates)
    degrees = bool(ik.get("in_degrees", True))
    q = np.column_stack([_array(path, coordinates, c, time.size) for c in names])
    if degrees:
        rotational = [i for i, c in enumerate(names) if c not in LINEAR_COORDINATES]
        q[:, rotational] = np.radians(q[:, rotational])
    grf_time = _time(path, grf, "time_s")
    if grf_time[0] > time[0] + 1e-6 or grf_time[-1] < time[-1] - 1e-6:
        raise HexoInputError(f"{path}: field 'grf.time_s' spans {grf_time[0]:g}-{grf_time[-1]:g} s, which does not "
                             f"cover the motion's {time[0]:g}-{time[-1]:g} s")
    feet_data = grf.get("feet", {})
    feet = {}
    for side in FEET:
        if side not in feet_data:
            raise HexoInputError(f"{path}: missing field 'grf.feet.{side}'")
        foot = feet_data[side]
        force = np.column_stack([_array(path, foot, f, grf_time.size) for f in ("force_x_N", "force_y_N")])
        feet[side] = FootReaction(force, _array(path, foot, "cop_x_m", grf_time.size))
    plate = grf.get("plate_surface_y_m", 0.0)
    if not isinstance(plate, (int, float)) or not np.isfinite(plate):
        raise HexoInputError(f"{path}: field 'grf.plate_surface_y_m' must be a number, got {plate!r}")
    return ReferenceTrial(name=str(data.get("name", Path(path).stem)), path=Path(path), source=data.get("source", {}),
                          model=str(data["model"]), time_s=time, coordinates=names, q=q, grf_time_s=grf_time,
                          plate_surface_y_m=float(plate), feet=feet)
