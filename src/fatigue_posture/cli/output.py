"""What every subcommand shares: where text goes, option and output checks, JSON to a file or stdout, the report of a result.

* Results go to stdout; progress, logs and "wrote FILE" lines go to stderr; ``--quiet`` silences logs and progress,
  ``--verbose`` adds detail. With ``--json -`` the JSON is the only thing on stdout and the results move to stderr.
* Errors are one line on stderr (``fatigue-posture: error: …``); the exit code comes from the exception (:mod:`fatigue_posture.errors`).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import EXIT_NO_ANSWER, EXIT_OK, InputError, Terminated

__all__ = ["Console", "STDOUT", "check_count", "check_fields", "check_value", "check_outputs", "check_out_dir", "check_output_path",
           "ctrl_c_ends", "finite", "fmt_deg", "option_name", "polish_progress", "report", "seconds", "seconds_cell", "write_out_dir"]

#: the ``--json`` value meaning standard output
STDOUT = "-"
def option_name(attr: str) -> str:
    """The option of an ``args`` attribute: ``"max_cycles"`` → ``"--max-cycles"``."""
    return "--" + attr.replace("_", "-")


def finite(name: str, values: Iterable[float]) -> None:
    """Every value of option ``name`` must be a finite number."""
    for v in values:
        if not math.isfinite(v):
            raise InputError(f"{name}: every value must be a finite number, got {v}")


def check_count(option: str, value: int | None, lo: int, hi: int, note: str = "") -> None:
    """An integer option in [lo, hi] (``None``: not given): "``option`` must be >= lo and <= hi``note``, got …"."""
    if value is not None and not lo <= value <= hi:
        raise InputError(f"{option} must be >= {lo} and <= {hi}{note}, got {value}")


def check_value(option: str, value: Any, leaf: Any, note: str = "") -> None:
    """A number option in the range of its request field (``leaf``, a :class:`~fatigue_posture.fields.Num`), or a
    :class:`~fatigue_posture.fields.FieldError` naming the option: "must be >= 1 and <= 12" (an integer), "must be in
    [0, 60] s" (a number with both bounds); a value that is not finite: "``option``: every value must be a finite number"."""
    from ..fields import FieldError

    finite(option, [value])
    try:
        leaf.check(option, value)
    except FieldError as exc:
        rng = leaf.describe().removeprefix("an integer ").removeprefix("a number ")
        if not leaf.integer and leaf.ge is not None and leaf.le is not None:
            rng = f"in [{leaf.ge:g}, {leaf.le:g}] {leaf.unit}"
        got = value if leaf.integer else f"{value:g}"
        raise FieldError(f"{option} must be {rng}{note}, got {got}", field=option, value=value, valid=exc.valid) from None


def check_fields(args: argparse.Namespace, request: Any, *attrs: str) -> None:
    """The given options ``attrs`` (``args`` attributes) checked against their fields of ``request`` (:func:`check_value`)."""
    fields = {f.name: f for f in request.fields()}
    for attr in attrs:
        if getattr(args, attr) is not None:
            check_value(option_name(attr), getattr(args, attr), fields[attr].leaf)


def fmt_deg(rad: float) -> str:
    """An angle for people: degrees with one decimal."""
    return f"{math.degrees(rad):.1f}"


def seconds(t: float) -> str:
    """A time for a sentence: s with 3 decimals, or "held forever" (``inf``)."""
    return f"{t:.3f} s" if math.isfinite(t) else ("held forever" if t > 0 else f"{t} s")


def seconds_cell(t: float) -> str:
    """A time for a table cell: s with 3 decimals, or "forever" (``inf``)."""
    return f"{t:.3f}" if math.isfinite(t) else ("forever" if t > 0 else str(t))


class Console:
    """Where a subcommand's text goes (module docstring)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.quiet = bool(getattr(args, "quiet", False))
        self.verbose = bool(getattr(args, "verbose", False))
        self.json_to_stdout = str(getattr(args, "json", None) or "") == STDOUT

    def result(self, text: str = "") -> None:
        """A line of the results (stdout, or stderr when stdout carries the JSON)."""
        print(text, file=sys.stderr if self.json_to_stdout else sys.stdout, flush=True)

    def log(self, text: str, level: int = 1) -> None:
        """A log line on stderr: level 1 unless --quiet, level 2 only with --verbose."""
        if self.quiet or (level >= 2 and not self.verbose):
            return
        print(text, file=sys.stderr, flush=True)

    def warn(self, text: str) -> None:
        """A warning on stderr (even with --quiet)."""
        print(f"fatigue-posture: warning: {text}", file=sys.stderr, flush=True)

    def no_answer(self, text: str) -> None:
        """The one line saying why there is no answer (stderr)."""
        print(f"fatigue-posture: {text}", file=sys.stderr, flush=True)

    def progress(self) -> bool:
        """Whether progress bars are shown."""
        return not self.quiet

    def write_json(self, target: str | Path, payload: Any) -> None:
        """Write ``payload`` as JSON to the file ``target`` (atomically) or to stdout for ``-``."""
        from ..io import json_text, write_json

        if str(target) == STDOUT:  # (a closed stdout is refused by check_outputs, before computing)
            sys.stdout.write(json_text(payload))
            sys.stdout.flush()
            return
        write_json(target, payload)
        self.log(f"wrote {target}")


# ---------------------------------------------------------------- outputs checked before computing
def check_outputs(args: argparse.Namespace, kind: str | None = None) -> None:
    """The subcommand's ``--json`` (``-`` or a writable file), ``--plot`` (an image file) and, for a run of ``kind``,
    ``--out DIR`` (creatable, and not another kind of run's folder), checked before computing."""
    target = getattr(args, "json", None)
    if target is not None and str(target) == STDOUT and sys.stdout is None:
        raise InputError("--json -: standard output is closed; give a file name")
    if target is not None and str(target) != STDOUT:
        check_output_path(target, "--json")
    check_output_path(getattr(args, "plot", None), "--plot", image=True)
    if kind is not None:
        check_out_dir(getattr(args, "out", None), kind)


def check_output_path(path: str | Path | None, option: str, image: bool = False) -> None:
    """Check an output file option (``--plot``, ``--html``) before computing; ``None``: not given."""
    from ..io import check_output_file

    if path is not None:
        check_output_file(Path(path), option, image=image)


def check_out_dir(path: str | Path | None, kind: str | None, compatible: tuple[str, ...] = ()) -> None:
    """Check ``--out DIR`` before computing: creatable, and (``kind``) not another kind of run's folder."""
    from ..io import check_output_claim, check_output_dir

    if path is not None:
        check_output_dir(Path(path), "--out")
        if kind is not None:
            check_output_claim(Path(path), kind, compatible=compatible)


# ---------------------------------------------------------------- the report of a result
def polish_progress(con: Console, *stages: str) -> Callable[[int, int, dict], None]:
    """A solver's progress callback: one ``--verbose`` line per run; after the last run of a stage, the next stage's name."""
    names = list(stages)

    def progress(k: int, n: int, summary: dict) -> None:
        con.log(f"  {names[0]} {k + 1}/{n} ({summary['start']}): {summary['status']}, T = {summary['T']:.3f} s,"
                f" {summary['iterations']} iterations", level=2)
        if k + 1 == n and len(names) > 1:
            names.pop(0)

    return progress


def report(con: Console, args: argparse.Namespace, result: Any, show: Callable[[Console, Any], None], payload: Callable[[], Any],
           not_an_answer: str, kind: str, first: str, draw: Callable[[Path], list], summary: str = "") -> int:
    """The end of ``solve`` and ``lift``: the printed result, ``--out`` (:func:`write_out_dir`: the result as ``first``, then
    ``draw(DIR)``, the plots and viewer.html), ``--json``, the exit code. A result that is not an answer is one line on stderr
    and exit 1, unless ``--allow-failure``: then a log line (``not_an_answer``) and all that anyway."""
    if not result.success:
        con.no_answer(result.message)
        if not args.allow_failure:
            return EXIT_NO_ANSWER
        con.log(f"--allow-failure: {not_an_answer}")
    show(con, result)
    if args.out:
        write_out_dir(con, args.out, kind, first, lambda out: [result.save(out / first), *draw(out)], summary)
    if args.json:
        con.write_json(args.json, payload())
    return EXIT_OK


def write_out_dir(con: Console, out: str | Path, kind: str, first: str, write: Callable[[Path], list], summary: str = "") -> None:
    """``--out DIR``: DIR claimed for a run of ``kind`` (created); ``write(DIR)`` writes the files and lists them. Logged:
    "writing ``first``, the plots and viewer.html to DIR/ ...", each file (``--verbose``), their number (``summary`` after)."""
    from ..io import claim_output_dir

    out = claim_output_dir(out, kind)
    con.log(f"writing {first}, the plots and viewer.html to {out}/ ...")
    paths = write(out)
    for p in paths:
        con.log(f"wrote {p}", level=2)
    con.log(f"wrote {len(paths)} files to {out}/{summary}")


@contextmanager
def ctrl_c_ends() -> Iterator[None]:
    """A serving command ends with Ctrl-C: acknowledged, not an interruption to report (exit 0). A signal
    (:class:`~fatigue_posture.errors.Terminated`: SIGTERM, SIGHUP) is re-raised: the CLI exits 128 + N after the clean-ups."""
    try:
        yield
    except KeyboardInterrupt as exc:
        if isinstance(exc, Terminated):
            raise
        from ..interrupts import acknowledge

        acknowledge()
