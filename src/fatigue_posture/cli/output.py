"""What every subcommand shares: where text goes, output checks, JSON to a file or stdout, degrees.

* Results go to stdout; progress, logs and "wrote FILE" lines go to stderr;
  ``--quiet`` silences logs and progress, ``--verbose`` adds detail. With
  ``--json -`` the JSON is the only thing on stdout and the human-readable
  results move to stderr.
* Errors are one line on stderr (``fatigue-posture: error: …``); the exit
  code comes from the exception (:mod:`fatigue_posture.errors`).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import InputError

__all__ = ["Console", "STDOUT", "check_json_target", "finite", "fmt_deg", "bad_input"]

#: the ``--json`` value meaning standard output
STDOUT = "-"


def bad_input(message: str) -> InputError:
    """An :class:`InputError` (exit code 2) for a command-line option."""
    return InputError(message)


def finite(name: str, values) -> None:
    """Every value of option ``name`` must be a finite number."""
    for v in values:
        if not math.isfinite(v):
            raise bad_input(f"{name}: every value must be a finite number, got {v}")


def fmt_deg(rad: float) -> str:
    """An angle for people: degrees with one decimal."""
    return f"{math.degrees(rad):.1f}"


class Console:
    """Where a subcommand's text goes (module docstring)."""

    def __init__(self, args):
        self.quiet = bool(getattr(args, "quiet", False))
        self.verbose = bool(getattr(args, "verbose", False))
        self.json_to_stdout = str(getattr(args, "json", None) or "") == STDOUT

    @property
    def results_stream(self):
        return sys.stderr if self.json_to_stdout else sys.stdout

    def result(self, text: str = "") -> None:
        """A line of the results (stdout, or stderr when stdout carries the JSON)."""
        print(text, file=self.results_stream, flush=True)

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

    def write_json(self, target, payload) -> None:
        """Write ``payload`` as JSON to the file ``target`` (atomically) or to stdout for ``-``."""
        from ..io import json_text, write_json

        if str(target) == STDOUT:
            sys.stdout.write(json_text(payload))
            sys.stdout.flush()
            return
        write_json(target, payload)
        self.log(f"wrote {target}")


def check_json_target(target, option: str = "--json") -> None:
    """Check a ``--json`` value before computing: ``-`` or a writable file path."""
    from ..io import check_output_file

    if target is None or str(target) == STDOUT:
        return
    check_output_file(Path(target), option)
