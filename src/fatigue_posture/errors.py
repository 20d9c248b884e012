"""One exception hierarchy for the whole package: a one-line message and the command line's exit code.

* :class:`InputError` (also a ``ValueError``): bad input (an option, a file, a value out of range), exit code 2.
* :class:`NoAnswerError`: the computation ran but gave no valid answer (infeasible, not converged), exit code 1;
  ``.result`` says why (pink's ``NoSolutionFound``).
* :class:`InfrastructureError` (also a ``RuntimeError``): a worker process, a Dask cluster or the meshcat server failed, exit code 1.
* :class:`OutputError` (also an ``OSError``): a file could not be written (disk full, permission), exit code 3.

Interruptions are not errors: Ctrl-C is ``KeyboardInterrupt`` (exit code 130) and the command line turns SIGTERM
and SIGHUP into :class:`Terminated`, a ``KeyboardInterrupt`` carrying the signal number (exit code 128 + signal),
so every ``finally`` runs and nothing half-done is written as a result.
"""

from __future__ import annotations

__all__ = ["shown", "FatiguePostureError", "InputError", "NoAnswerError", "InfrastructureError", "OutputError", "Terminated",
           "EXIT_OK", "EXIT_NO_ANSWER", "EXIT_BAD_INPUT", "EXIT_OUTPUT", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_NO_ANSWER = 1
EXIT_BAD_INPUT = 2
EXIT_OUTPUT = 3
EXIT_INTERRUPTED = 130


def shown(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, so that a message stays one short line (an integer of 400 digits is named by
    its length)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 200:
        try:
            return f"an integer of {len(str(abs(value)))} digits"
        except ValueError:  # more digits than Python prints (sys.get_int_max_str_digits)
            return "an integer of thousands of digits"
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print
        text = type(value).__name__
    return text if len(text) <= limit else text[: limit - 1] + "…"


class FatiguePostureError(Exception):
    """Base class: a one-line message and the command line's exit code."""

    exit_code = EXIT_NO_ANSWER

    def __str__(self) -> str:
        text = super().__str__().strip()
        return text.splitlines()[0] if text else type(self).__name__


class InputError(FatiguePostureError, ValueError):
    """Bad input: the message says what is wrong and what is valid (exit code 2)."""

    exit_code = EXIT_BAD_INPUT


class NoAnswerError(FatiguePostureError):
    """The computation ran but has no valid answer (exit code 1); ``result`` says why."""

    exit_code = EXIT_NO_ANSWER

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class InfrastructureError(FatiguePostureError, RuntimeError):
    """A worker pool, a cluster or a server failed around the computation (exit code 1)."""

    exit_code = EXIT_NO_ANSWER


class OutputError(FatiguePostureError, OSError):
    """A file could not be written; the message names it (exit code 3)."""

    exit_code = EXIT_OUTPUT


class Terminated(KeyboardInterrupt):
    """Stopped by a signal (SIGTERM, SIGHUP): exit code 128 + signal; a ``KeyboardInterrupt``, so Ctrl-C's clean-ups run."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def __str__(self) -> str:
        import signal

        try:
            return f"terminated by {signal.Signals(self.signum).name}"
        except ValueError:
            return f"terminated by signal {self.signum}"
