"""MkDocs hook: the reference pages made from the code, so nothing is written twice.

* ``reference/cli.md`` from the argparse parser of ``fatigue-posture`` (every subcommand, option, unit and default);
* ``reference/experiment-keys.md`` from the experiment-file validator itself: each table's valid keys and each key's type, unit and
  range are read from the one-line errors the loader gives for an unknown key and for a wrong value, so the page lists what the code
  accepts, not what someone remembered to write down.

The same functions are imported by ``tests/test_docs.py`` (the pages are complete: every subcommand, every key of every table).
"""

from __future__ import annotations

import argparse
import re
from typing import Any

#: the tables of an experiment file, each as (path, a raw experiment that puts ``{"zz_probe": 1}`` in it)
_TABLES: tuple[tuple[str, Any], ...] = (
    ("(top level)", lambda v: v),
    ("model", lambda v: {"model": v}),
    ("subject", lambda v: {"subject": v}),
    ("task", lambda v: {"task": v}),
    ("task.lower_body_reference_deg", lambda v: {"task": {"lower_body_reference_deg": v}}),
    ("fatigue", lambda v: {"fatigue": v}),
    ("fatigue.initial_state", lambda v: {"fatigue": {"initial_state": {"MR": 0.0, "MA": 1.0, "MF": 0.0, **v}}}),
    ("fatigue.joints", lambda v: {"fatigue": {"joints": v}}),
    ("fatigue.joints.JOINT", lambda v: {"fatigue": {"model": "3cc-r", "joints": {"elbow": v}}}),
    ("solver", lambda v: {"solver": v}),
    ("sweep", lambda v: {"sweep": {"cases": [{}], **v}}),
    ("uncertainty", lambda v: {"uncertainty": v}),
    ("max_load", lambda v: {"max_load": {"required_endurance_s": 60, **v}}),
    ("timeline", lambda v: {"timeline": {"phase": [{"kind": "hold", "duration_s": 10}], **v}}),
    ("[timeline.phase]", lambda v: {"timeline": {"phase": [{"kind": "hold", "duration_s": 10, **v}]}}),
    ("lift", lambda v: {"lift": v}),
    ("lift.sweep", lambda v: {"lift": {"sweep": {"box_mass_kg": [10], **v}}}),
)
_PROBE = "zz_probe"
_WRONG = ["zz_wrong"]


def _error(raw: dict) -> str:
    from fatigue_posture.studies.load import experiment_from_dict

    try:
        experiment_from_dict(raw)
    except ValueError as exc:
        return str(exc)
    return ""


def experiment_tables() -> list[tuple[str, list[tuple[str, str]]]]:
    """Every table of an experiment file with its keys, each with the type the validator asks for ("" when it gives none)."""
    out = []
    for name, wrap in _TABLES:
        message = _error(wrap({_PROBE: 1}))
        found = re.search(r"valid keys in \[.*?\]+[^:]*: (.*)$", message)
        if not found:
            raise RuntimeError(f"the experiment loader no longer names the valid keys of [{name}]: {message}")
        keys = [k.strip() for k in found.group(1).split(",")]
        out.append((name, [(key, _key_type(wrap, key)) for key in keys]))
    return out


def _key_type(wrap, key: str) -> str:
    """What ``key`` must be, from the validator's message for a wrong value (an array's: each element's rule), else its own words."""
    message = _error(wrap({key: _WRONG}))
    found = re.search(r"(\[0\])?: (must be .*?)(?:, got .*)?$", message)
    if found:
        return ("an array; each " if found.group(1) else "") + found.group(2).removeprefix("must be ")
    said = message.split(": ", 1)[-1] if key in message else ""
    return said.replace("unknown joint 'zz_wrong'; valid: ", "an array of joint names: ")


def experiment_keys_page() -> str:
    lines = ["# Experiment file keys", "",
             "Generated from the experiment-file validator when the site is built: each table's valid keys and what each key must be, "
             "as the loader checks them (the same words as its one-line errors). Every key is optional unless it says *required*; a "
             "missing key takes the paper's value. The annotated example with every default is on "
             "[Experiment files](../guide/experiments.md#every-key-annotated).", ""]
    for table, keys in experiment_tables():
        heading = "Top level" if table.startswith("(") else f"`{table if table.startswith('[') else f'[{table}]'}`"
        lines += [f"## {heading}", "", "| key | must be |", "|---|---|", *(f"| `{key}` | {_cell(kind) or '—'} |" for key, kind in keys), ""]
    return "\n".join(lines)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


#: typical wall time of each command on the 2-core machine of docs/performance.md (whole process, measured by running it)
RUNTIMES = {
    "torques": "0.7 s", "simulate": "under 1 s", "schedule": "about 6 s (examples/work_rest.toml, an 8-hour shift)",
    "solve": "0.5 s; 6 s with --out (plots, viewer page); switching with 4 phases about 6 s", "plot": "about 5 s",
    "show": "2 s to write --html; then serves until Ctrl-C", "run": "7–80 s for the examples (the lift sweep is the longest)",
    "max-load": "about 1 s per required time; --check about 3 s",
    "lift": "about 7 s (12 s with --out); --replan up to about 25 min (about 5 s per re-plan, at most 299 by default)",
    "app": "serves until Ctrl-C; a hold answers in 60–80 ms",
}


def cli_page() -> str:
    from fatigue_posture.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lines = ["# Command line", "",
             "Generated from the `fatigue-posture` argument parser when the site is built. `fatigue-posture COMMAND --help` prints the "
             "same. Results go to stdout; progress, logs and \"wrote FILE\" lines to stderr; `--json -` writes the JSON to stdout.", "",
             "Exit codes: **0** success; **1** the computation ran but gave no valid answer (infeasible or not converged; the reason is "
             "one line on stderr); **2** bad input (one line saying what is wrong and what is valid); **3** a file could not be written "
             "(the message names it); **130** interrupted (Ctrl-C; `run` resumes when run again), **143** terminated (SIGTERM).", "",
             "| command | what it does | typical runtime (2 cores) |", "|---|---|---|"]
    helps = {choice.dest: choice.help for choice in sub._choices_actions}
    lines += [f"| [`{name}`](#{name}) | {_cell(helps.get(name) or '')} | {RUNTIMES.get(name, '—')} |" for name in sub.choices]
    lines.append("")
    for name, p in sub.choices.items():
        lines += _command(name, p, helps.get(name) or "")
    return "\n".join(lines)


def _command(name: str, p: argparse.ArgumentParser, summary: str) -> list[str]:
    formatter = p._get_formatter()
    usage = " ".join(p.format_usage().split())[len("usage: "):]
    lines = [f"## {name}", "", summary[:1].upper() + summary[1:] + ".", "", "```text", usage, "```", ""]
    if name in RUNTIMES:
        lines += [f"Typical runtime on 2 cores: {RUNTIMES[name]}.", ""]
    if p.description and p.description != summary:
        lines += [p.description, ""]
    lines += ["| option | meaning |", "|---|---|"]
    for action in p._actions:
        if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
            continue
        if action.option_strings:
            takes = "" if action.nargs == 0 else " " + formatter._format_args(action, action.dest.upper())
            names = ", ".join(action.option_strings) + takes
        else:
            names = action.metavar or action.dest
        lines.append(f"| `{names}` | {_cell(formatter._expand_help(action) if action.help else '')} |")
    return lines + [""]


#: the API reference's sections: title → the public names of ``fatigue_posture`` in it (every public name is in one; tested)
API_SECTIONS = {
    "Analyses": "solve max_load simulate simulate_timeline schedule work_rest lift run paper_task",
    "Studies": "run_experiment load_experiment",
    "Results": "SolveResult MaxLoadResult StrategyResult ScheduleResult LiftResult ResultRecord ConstantLoadResult JointTimeline "
               "StaticsResult NioshResult ExperimentOutcome UncertaintyResult load_result",
    "Figures and the viewer": "plot_fatigue plot_posture plot_summary show",
    "Tasks and models": "Task LiftTask Schedule load_model load_parameters",
    "Errors": "FatiguePostureError InputError FieldError",
    "Your own analyses": "register declare Analysis Request",
}


def api_page() -> str:
    import fatigue_posture

    lines = ["# Python API", "",
             "Generated from the docstrings of the public names of `fatigue_posture` (`import fatigue_posture as fp`) when the site is "
             "built. SI units everywhere (m, kg, N, N·m, rad, s). Every result type is exported and every result file starts with its "
             "`kind`; `fp.load_result` reads any of them and checks it.", ""]
    for title, names in API_SECTIONS.items():
        lines += [f"## {title}", ""]
        for name in names.split():
            module, _ = fatigue_posture._LAZY[name]
            lines += [f"::: {module}.{name}", "    options:", "      heading_level: 3", ""]
    return "\n".join(lines)


_RUNTIME = re.compile(r"^<!--\s*runtime:\s*(.*?)\s*-->[ \t]*$", re.M)


def on_page_markdown(markdown, page, config, files):
    """Show each block's stated runtime (``<!-- runtime: ... -->``, which tests/test_docs.py also reads) above the block."""
    return _RUNTIME.sub(lambda m: f'<p class="runtime"><small>Runtime on 2 cores: {m.group(1)}.</small></p>\n\n', markdown)


def on_files(files, config):
    """Add the generated pages to the site (mkdocs >= 1.6: ``File.generated``)."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, "reference/cli.md", content=cli_page()))
    files.append(File.generated(config, "reference/experiment-keys.md", content=experiment_keys_page()))
    files.append(File.generated(config, "reference/api.md", content=api_page()))
    return files
