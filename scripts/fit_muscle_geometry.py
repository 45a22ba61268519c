"""Fit gait2392 knee-muscle geometry and extract Thelen2003 parameters into
``hexo_drake/data/gait2392_knee_muscles.json``.

Run once with the ``opensim`` extra installed; the JSON ships so that run time needs no OpenSim:

    python scripts/fit_muscle_geometry.py ../shared/models/opensim/gait2392_thelen2003muscle_nogeom.osim

The fits (length and moment arm vs knee and hip flexion) and the parameters are those of
:mod:`hexo_drake.muscles.opensim_fit` (its module doc), which the import of a user's model uses too, here on the
1° × 2.5° grid (Delp et al. 1990, IEEE TBME 37:757-767; model CC BY 3.0). What this script adds for gait2392, the
generic model that hexo scales to a subject: how l_mt scales with each segment. OpenSim's Scale tool moves every
path point with its body, so with per-segment length scales s_k the length scales approximately as Π_k s_k^e_k,
where e_k = ∂ln l_mt/∂ln s_k (found by scaling one body at a time by 1 %, at hip 90 deg, averaged over the knee
range, then normalised to Σ_k e_k = 1 so a uniform scale is exact).

Conventions at this edge: OpenSim knee_angle_r = -θ; hip_flexion_r = h; OpenSim's moment arm is
positive for an extension moment, hexo's r_flex = -dl_mt/dθ is positive for flexors (DESIGN §4).
"""

import argparse
import datetime
import json
from pathlib import Path

import numpy as np
import opensim

from hexo_drake.muscles import opensim_fit
from hexo_drake.muscles.geometry import EMG_MUSCLES, OTHER_KNEE_MUSCLES
from hexo_drake.muscles.opensim_fit import (HIP_DEGREE, HIP_RANGE_DEG, KNEE_DEGREE, KNEE_RANGE_DEG, SEATED_HIP_DEG,
                                            SLOPE_WEIGHT_RAD, FitGrid)

GRID = FitGrid(knee_step_deg=1.0, hip_step_deg=2.5)
SCALE_BODIES = {"pelvis": ("pelvis",), "thigh": ("femur_r",), "shank": ("tibia_r",),
                "foot": ("talus_r", "calcn_r", "toes_r")}
GASTROCNEMII = ("med_gas_r", "lat_gas_r")

CITATION = ("Delp SL, Loan JP, Hoy MG, Zajac FE, Topp EL, Rosen JM (1990) An interactive graphics-based "
            "model of the lower extremity to study orthopaedic surgical procedures. IEEE Trans Biomed Eng "
            "37:757-767; OpenSim gait2392 model, CC BY 3.0 (Delp, Loan, Hoy, Zajac, Topp, Rosen, Thelen, "
            "Anderson, Seth)")
THELEN_CITATION = ("Thelen DG (2003) Adjustment of muscle mechanics model parameters to simulate dynamic "
                   "contractions in older adults. J Biomech Eng 125:70-77, as OpenSim's Thelen2003Muscle")


def _load(osim_path: Path):
    opensim.Logger.setLevelString("error")
    model = opensim.Model(str(osim_path))
    return model, opensim_fit.rest_state(model)


def fit_muscles(osim_path: Path, names) -> dict[str, dict]:
    """Geometry fits of ``names`` on the 1° × 2.5° grid (:func:`hexo_drake.muscles.opensim_fit.fit_muscles`)."""
    model, state = _load(osim_path)
    return opensim_fit.fit_muscles(model, state, names, GRID)


def _seated_lengths(model, state, names, knee_rad) -> np.ndarray:
    return opensim_fit.lengths(model, state, names, knee_rad, np.radians([SEATED_HIP_DEG]))[:, 0, :]


def scale_exponents(osim_path: Path, names, factor: float = 1.01) -> dict[str, dict[str, float]]:
    """e_k = ∂ln l_mt/∂ln s_k per segment k (see module doc), averaged over the seated knee range."""
    knee = GRID.knee_rad()
    model, state = _load(osim_path)
    reference = _seated_lengths(model, state, names, knee)
    exponents = {name: {} for name in names}
    for segment, bodies in SCALE_BODIES.items():
        model, state = _load(osim_path)
        scales = opensim.ScaleSet()
        for body in bodies:
            scale = opensim.Scale()
            scale.setSegmentName(body)
            scale.setScaleFactors(opensim.Vec3(factor, factor, factor))
            scale.setApply(True)
            scales.cloneAndAppend(scale)
        model.scale(state, scales, True)
        state = model.initSystem()
        scaled = _seated_lengths(model, state, names, knee)
        for k, name in enumerate(names):
            exponents[name][segment] = float(np.mean(np.log(scaled[k] / reference[k])) / np.log(factor))
    # Normalise so that a uniform scale s scales every length by exactly s (the 1 % differences above
    # sum to 1 within ~0.5 %).
    return {name: {k: v / sum(e.values()) for k, v in e.items()} for name, e in exponents.items()}


def build(osim_path: Path) -> dict:
    names = EMG_MUSCLES + OTHER_KNEE_MUSCLES
    fits = fit_muscles(osim_path, names)
    exponents = scale_exponents(osim_path, names)
    parameters = opensim_fit.muscle_parameters(opensim, _load(osim_path)[0], names)
    muscles = {}
    for name in names:
        entry = {"emg_muscle": name in EMG_MUSCLES, **fits[name], "segment_scale_exponents": exponents[name],
                 "thelen2003": parameters[name]}
        if name in GASTROCNEMII:
            entry["note"] = "biarticular knee-ankle muscle: geometry fitted at ankle_angle_r = 0 (neutral) only"
        muscles[name] = entry
    return {
        "source": f"OpenSim gait2392 ({osim_path.name})",
        "citation": CITATION,
        "muscle_model_citation": THELEN_CITATION,
        "license": "CC BY 3.0",
        "generator": "scripts/fit_muscle_geometry.py",
        "opensim_version": opensim.__version__,
        "date": datetime.date.today().isoformat(),
        "conventions": {
            "theta": "knee flexion (rad), 0 at full extension, positive flexing; OpenSim knee_angle_r = -theta",
            "hip": "hip flexion (rad), OpenSim hip_flexion_r; other coordinates 0",
            "r_flex": "-dl_mt/dtheta (m), positive for flexors; OpenSim's moment arm = -r_flex",
        },
        "fit": {
            "basis": "l_mt(theta, hip) = sum_ij coefficients[i][j] * theta**i * hip**j (m, rad)",
            "knee_range_deg": list(KNEE_RANGE_DEG), "knee_step_deg": GRID.knee_step_deg,
            "hip_range_deg": list(HIP_RANGE_DEG), "hip_step_deg": GRID.hip_step_deg,
            "knee_degree": KNEE_DEGREE, "hip_degree": HIP_DEGREE,
            "one_joint_muscles": f"hip degree 0, sampled at hip {SEATED_HIP_DEG} deg",
            "slope_weight_rad": SLOPE_WEIGHT_RAD,
            "objective": "least squares on l_mt and on slope_weight_rad * (r_flex - OpenSim's -moment arm)",
            "scale_exponents": "d ln l_mt / d ln s_segment at hip 90 deg, mean over the knee range",
        },
        "muscles": muscles,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("osim", type=Path, help="gait2392_thelen2003muscle_nogeom.osim (full model)")
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).resolve().parents[1] / "hexo_drake/data/gait2392_knee_muscles.json")
    args = parser.parse_args()
    data = build(args.osim)
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    for name, m in data["muscles"].items():
        print(f"{name:11s} hip={m['hip_dependent']!s:5s} rms l_mt {m['fit_rms_length_m'] * 1e3:.4f} mm "
              f"(max {m['fit_max_length_m'] * 1e3:.3f}), rms r_flex {m['fit_rms_r_flex_m'] * 1e3:.3f} mm "
              f"(max {m['fit_max_r_flex_m'] * 1e3:.3f})")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
