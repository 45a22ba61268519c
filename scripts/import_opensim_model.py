"""Import an OpenSim gait2392-family model into what hexo ships: ``hexo_drake/data/opensim_<name>.json`` (the
model description: bodies, joints, coupled-knee splines, coordinates and the knee muscles' fitted geometry and
parameters, with provenance) and
``models/urdf/opensim_<name>.urdf`` (the same tree for URDF viewers; the couplings live in the JSON).

Run once with the ``opensim`` extra installed; run time then needs no OpenSim:

    python scripts/import_opensim_model.py ../shared/data/gait10dof18musc/subject01.osim --name subject01

The import is verified against OpenSim on random states (body poses and InverseDynamicsSolver generalized
forces, :func:`hexo_drake.models.opensim_import.verify_against_opensim`); the figures are stored in the JSON's
``verification``. Licence of the gait2392 family: CC BY 3.0 (the models' ``<credits>``: Delp et al. 1990,
Yamaguchi & Zajac 1989, Anderson & Pandy 1999/2001, A. Seth).
"""

import argparse
from pathlib import Path

import opensim

from hexo_drake.models.opensim_import import import_osim

REPO = Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("osim", type=Path)
    parser.add_argument("--name", required=True, help="the model's name in hexo (e.g. subject01)")
    args = parser.parse_args()
    description = import_osim(args.osim)
    description.data["name"] = args.name
    description.data["generator"] = (f"scripts/import_opensim_model.py (hexo_drake.models.opensim_import.import_osim) "
                                     f"with opensim {opensim.__version__}")
    json_path = REPO / "hexo_drake" / "data" / f"opensim_{args.name}.json"
    urdf_path = REPO / "models" / "urdf" / f"opensim_{args.name}.urdf"
    description.save(json_path, urdf_path)
    print(f"wrote {json_path} and {urdf_path}; verification: {description.data['verification']}")


if __name__ == "__main__":
    main()
