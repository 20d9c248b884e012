"""Command-line interface: ``fatigue-posture SUBCOMMAND ...``.

Exit codes: 0 success; 2 bad input (one line on stderr saying what is wrong
and what is valid); 1 the computation ran but gave no valid answer.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Sequence

__all__ = ["main", "CliError"]

EXIT_OK = 0
EXIT_NO_RESULT = 1
EXIT_BAD_INPUT = 2


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump)."""

    def error(self, message: str):  # noqa: D102
        raise CliError(f"{message} (see '{self.prog} --help')")


def _finite(name: str, values: Sequence[float]) -> None:
    for v in values:
        if not math.isfinite(v):
            raise CliError(f"{name}: every value must be a finite number, got {v}")


def write_json_atomic(path: str | Path, payload: dict) -> Path:
    """Write JSON to ``path`` via a temporary file, so no half-written file is left."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise CliError(f"cannot write {path}: directory {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(payload, fh, indent=2)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# ---------------------------------------------------------------- torques
def _cmd_torques(args) -> int:
    from .model import load_model
    from .statics import build_statics

    model = load_model(args.urdf)
    if len(args.q) != model.nq:
        raise CliError(
            f"--q takes {model.nq} values in the order {' '.join(model.joint_names)} (m, rad); got {len(args.q)}"
        )
    _finite("--q", args.q)
    _finite("--box-mass", [args.box_mass])
    if args.box_mass < 0:
        raise CliError(f"--box-mass must be >= 0 kg, got {args.box_mass}")
    result = build_statics(model).evaluate(args.q, args.box_mass)
    lo, hi = model.torque_limits()
    print(f"{'joint':<16} {'q':>10} {'torque':>11}  {'Table 5 range':>18}")
    for k, name in enumerate(model.joint_names):
        prismatic = not model.params.joint(name).revolute
        unit_q, unit_t = ("m", "N") if prismatic else ("rad", "N·m")
        print(
            f"{name:<16} {result.q[name]:>8.4f} {unit_q:<3} {result.torques[name]:>9.2f} {unit_t:<4}"
            f" [{lo[k]:.1f}, {hi[k]:.1f}]"
        )
    grf = result.ground_reaction
    print(f"ground reaction: fz = {grf['fz']:.2f} N, fy = {grf['fy']:.2f} N, moment = {grf['moment']:.2f} N·m (about x at the ankle)")
    print(f"ZMP z = {result.zmp_z_m:.4f} m; combined COM (z, y) = ({result.com['z']:.4f}, {result.com['y']:.4f}) m")
    if args.json:
        payload = {
            "torques": result.torques,
            "frames": result.frames,
            "zmp_z_m": result.zmp_z_m,
            "ground_reaction": result.ground_reaction,
            "segment_angles_rad": result.segment_angles_rad,
            "com": result.com,
            "q": result.q,
            "box_mass_kg": result.box_mass_kg,
            "units": {"torques": "N·m (revolute), N (prismatic)", "frames": "m", "angles": "rad"},
        }
        write_json_atomic(args.json, payload)
        print(f"wrote {args.json}")
    return EXIT_OK


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="fatigue-posture",
        description="Optimal box-carrying posture and endurance time (10-DOF planar human model, 3CC fatigue).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    t = sub.add_parser(
        "torques",
        help="joint torques, ground reaction and ZMP of a held posture",
        description="Statics of a held posture: joint torques with the foot–ground balance, frames, ZMP.",
    )
    t.add_argument(
        "--q",
        type=float,
        nargs="+",
        required=True,
        metavar="Q",
        help="10 joint values in the order global_forward global_up (m) global_rotation spine shoulder elbow hip knee ankle mtp (rad)",
    )
    t.add_argument("--box-mass", type=float, default=0.0, metavar="KG", help="box mass held at the wrist, kg (default: 0)")
    t.add_argument("--json", type=Path, metavar="PATH", help="also write the result as JSON (SI units)")
    t.add_argument("--urdf", type=Path, metavar="PATH", help="URDF of the human model (default: the bundled paper model)")
    t.set_defaults(func=_cmd_torques)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except CliError as exc:
        print(f"fatigue-posture: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, KeyError, OSError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"fatigue-posture: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
