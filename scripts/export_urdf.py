"""Export the paper's human model to models/urdf/human2d_10dof.urdf.

Usage: python scripts/export_urdf.py [--params PARAMS.toml] [--out PATH]
"""

import argparse
from pathlib import Path

from fatigue_posture.params import load_parameters
from fatigue_posture.body.urdf import write_urdf

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "models" / "urdf" / "human2d_10dof.urdf"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", type=Path, default=None, help="parameter TOML file (default: the paper's)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output URDF path (default: {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    path = write_urdf(args.out, load_parameters(args.params))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
