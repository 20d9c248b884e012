"""The app's exports: a result's main figure as PNG or SVG, and a one-page HTML report.

* :func:`figure_bytes`: the fatigue figure, drawn by the views the command line uses (hold:
  :func:`~fatigue_posture.views.plots.plot_fatigue`; switching: :func:`~fatigue_posture.views.strategy_plots.plot_strategy`;
  work–rest: :func:`~fatigue_posture.views.timeline_plots.plot_timeline`; lift:
  :func:`~fatigue_posture.views.lift_plots.plot_lift_cycles`), encoded in memory by
  :func:`fatigue_posture.views.figure.figure_bytes` (Agg, reproducible bytes).
* :func:`report_html`: one self-contained, printable HTML page (no scripts, no external resources, no date):
  the request's inputs with units, whether the solver converged, the endurance (s) and the failing joints,
  the kind's figures (posture or motion, fatigue) as inline SVG, and per kind the alternatives of the
  search, the cycles to failure and the NIOSH lifting index beside our prediction.

A result that is not an answer (``success`` false) is never drawn: :func:`figure_bytes` raises
:class:`~fatigue_posture.errors.InputError` and the report says "no answer" with the message, without
figures or numbers. Times in s, masses in kg, lengths in m, loads fractions of strength. Postures are
drawn with the bundled human model (the app's requests carry no URDF).
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Callable
from typing import Any, NamedTuple

from ..errors import InputError
from ..results import SolveResult
from ..results.lift import LiftResult
from ..results.schedule import ScheduleResult
from ..results.strategy import StrategyResult
from ..views.figure import figure_bytes as encode_figure
from ..views.figure import fmt_failure_condition
from ..views.lift_plots import plot_lift_cycle, plot_lift_cycles
from ..views.plots import plot_fatigue
from ..views.posture_plot import posture_figure
from ..views.schedule_viewer import hold_scene_result, posture_roots
from ..views.strategy_plots import plot_strategy, plot_strategy_postures
from ..views.timeline_plots import model_label, plot_timeline, schedule_label

__all__ = ["KINDS", "FIGURE_FORMATS", "SECTIONS", "Section", "figure_bytes", "report_html"]

#: the encodings of :func:`figure_bytes`
FIGURE_FORMATS = ("png", "svg")
#: request key → what it is (units are read from the key, :func:`_unit`)
_LABELS = {
    "box_mass_kg": "box mass", "wrist": "wrist (z forward, y up)", "pick": "pick (z, y)", "place": "place (z, y)",
    "subject": "subject", "fatigue_model": "fatigue model", "r": "3CC-r recovery factor r", "r_rule": "when r applies",
    "preset": "fatigue preset", "fatigue_parameters": "fatigue parameters", "search_points": "search grid postures",
    "seed": "seed", "strategy": "strategy", "phases": "postures in turn", "transition_s": "transition",
    "work_s": "hold (work)", "rest_s": "rest", "cycles": "cycles", "posture": "posture", "cycle_s": "lift cycle",
    "replan": "re-plan as the joints tire", "replan_every": "re-plan every (cycles)", "max_cycles": "most cycles",
    "intervals": "collocation intervals per phase",
}
_STYLE = """
@page { size: A4; margin: 9mm; }
body { font: 9pt/1.3 "DejaVu Sans", Arial, sans-serif; color: #111; margin: 0 auto; max-width: 200mm; }
h1 { font-size: 14pt; margin: 0 0 2mm; } h2 { font-size: 10.5pt; margin: 3mm 0 1mm; } p { margin: 1mm 0; }
.ok { color: #1b5e20; font-weight: bold; } .bad { color: #b71c1c; font-weight: bold; } th { background: #eee; }
table { border-collapse: collapse; margin: 1mm 0; } td, th { border: 1px solid #bbb; padding: 0.4mm 1.6mm; text-align: left; }
.figs { display: grid; grid-template-columns: 1fr 1fr; gap: 2mm; break-inside: avoid; }
figure { margin: 0; break-inside: avoid; } figcaption { font-size: 8pt; color: #444; }
figure svg { display: block; width: 100%; height: auto; max-height: 112mm; }
"""


Figures = list[tuple[Any, str]]


# ------------------------------------------------------------------ figures
def _hold_postures(r: SolveResult) -> Figures:
    return [(posture_figure(r), "The held posture, each fatigue joint's target load; other local optima dashed.")]


def _switching_postures(r: StrategyResult) -> Figures:
    return [(plot_strategy_postures(r), "The postures held in turn, each joint's target load (TL).")]


def _lift_postures(r: LiftResult) -> Figures:
    """The first cycle's motion."""
    return [(plot_lift_cycle(r), "The first cycle: joint angles, torques and target loads; the carry shaded.")]


def _workrest_postures(r: ScheduleResult) -> Figures:
    """Each distinct hold posture once."""
    out: Figures = []
    first: dict[Any, int] = {}
    for k, root in enumerate(posture_roots(r)):
        first.setdefault(root, k)
    for k in first.values():
        hold = r.holds[k]
        fig = posture_figure(hold_scene_result(r, k))
        z, y = (float(v) for v in hold["wrist"])
        fig.axes[0].set_title(f"Hold phase {hold['phase']} posture ({hold.get('posture')}): box {float(hold['box_mass_kg']):g} kg, "
                              f"wrist ({z:g}, {y:g}) m", fontsize=11)
        out.append((fig, f"The posture of hold phase {hold['phase']}, each fatigue joint's target load."))
    return out


def _encode(fig: Any, fmt: str) -> bytes:
    """``fig`` as ``fmt`` bytes in memory (reproducible), the figure cleared afterwards."""
    try:
        return encode_figure(fig, fmt)
    finally:
        fig.clear()


def _inline_svg(fig, k: int) -> str:
    """``fig`` as ``<svg>`` for the page, without XML prolog and metadata; ids prefixed ``f<k>-``, repeats (the views'
    gids) suffixed ``-<n>``: references keep the first, and matplotlib's referenced ids are hashes of their content."""
    text = _encode(fig, "svg").decode("utf-8")
    text = re.sub(r"<metadata>.*?</metadata>\s*", "", text[text.index("<svg"):], flags=re.S)
    p = f"f{k}-"
    seen: dict[str, int] = {}

    def unique(m) -> str:
        n = seen[m.group(2)] = seen.get(m.group(2), 0) + 1
        return f'{m.group(1)}id="{p}{m.group(2)}{f"-{n}" if n > 1 else ""}"'

    text = re.sub(r'(\s)id="([^"]*)"', unique, text)
    return text.replace('href="#', f'href="#{p}').replace("url(#", f"url(#{p}")


# ------------------------------------------------------------------ text
def _e(text) -> str:
    return html.escape(str(text))


def _number(v, spec: str = ".2f") -> str:
    """A number for the page ("—" if none; infinity, also JSON's "inf", as "∞")."""
    if v == "inf" or (isinstance(v, float) and math.isinf(v) and v > 0):
        return "∞"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
        return "—"
    return format(v, spec)


def _seconds(t) -> str:
    """A time for the page: "101.95 s", "∞ (never fails)", "—" (none)."""
    text = _number(t)
    return "∞ (never fails)" if text == "∞" else text if text == "—" else f"{text} s"


def _joints(names) -> str:
    return ", ".join(str(n) for n in names) if names else "none"


def _co_failing(r: Any) -> list[str]:
    """The joints failing together at the endurance time (the first alone when none is recorded with it)."""
    return list(r.co_failing_joints or ([r.failing_joint] if r.failing_joint else []))


def _table(head: list[str], rows: list[list]) -> str:
    """A table; every cell escaped."""
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


def _unit(key: str) -> str:
    if key in ("wrist", "pick", "place"):
        return "m"
    for suffix, unit in (("_per_s", "1/s"), ("_kg", "kg"), ("_m", "m"), ("_s", "s")):
        if key.endswith(suffix):
            return unit
    return ""


def _value(v, key: str = "") -> str:
    """A request value as text; nested objects with each key's unit."""
    if v is None:
        return "until failure" if key == "cycles" else "default"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_value(x) for x in v) + ")"
    if isinstance(v, dict):
        parts = []
        for k, x in v.items():
            numeric = isinstance(x, (int, float, list, tuple)) and not isinstance(x, bool)
            unit = _unit(str(k)) if numeric else ""
            parts.append(f"{k} {_value(x, str(k))}{' ' + unit if unit else ''}")
        return "{" + "; ".join(parts) + "}"
    return str(v)


def _inputs_table(inputs: dict) -> str:
    if not inputs:
        return "<p>No inputs given: every value is the default (the paper's case).</p>"
    rows = [[_LABELS.get(str(k), str(k)), k, _value(v, str(k)), _unit(str(k)) if not isinstance(v, dict) else ""]
            for k, v in inputs.items()]
    return _table(["input", "key", "value", "unit"], rows)


def _task_line(result: Any) -> str:
    """The task as solved (inputs, not answers): box, wrist, fatigue model."""
    task = result.inputs.get("task", {}) if isinstance(result.inputs, dict) else {}
    if not isinstance(task, dict) or "box_mass" not in task:
        return ""
    return (f"box {task['box_mass']:g} kg, wrist at ({task['wrist_z']:g}, {task['wrist_y']:g}) m, "
            f"fatigue model {task.get('fatigue_model', '3cc')}")


def _lift_task_line(result: LiftResult) -> str:
    """The lift as solved: box, pick and place, cycle, rest, fatigue model."""
    i = result.inputs
    (pz, py), (qz, qy) = i["pick_m"], i["place_m"]
    return (f"box {i['box_mass_kg']:g} kg from ({pz:g}, {py:g}) m to ({qz:g}, {qy:g}) m, {i['cycle_s']:g} s cycles, "
            f"{i['rest_s']:g} s rest, fatigue model {i.get('fatigue_model')}")


# ------------------------------------------------------------------ per kind
def _solver(result: Any) -> dict:
    return result.solver if isinstance(getattr(result, "solver", None), dict) else {}


def _hold_solver_line(r: SolveResult) -> str:
    s, rel = _solver(r), r.relative_resimulation_error
    agree = f"; the exact re-simulation agrees within {rel:.1e} (relative)" if math.isfinite(rel) else ""
    return f"The solver converged ({s.get('status')}, {s.get('iterations')} iterations){agree}."


def _switching_solver_line(r: StrategyResult) -> str:
    return (f"The solver converged ({_solver(r).get('status')}); the solve_ivp re-simulation gives "
            f"{_seconds(r.resimulated_endurance_time_s)}.")


def _workrest_solver_line(r: ScheduleResult) -> str:
    return "Every hold's posture converged (feasible, re-checked) and the timeline was simulated exactly."


def _lift_solver_line(r: LiftResult) -> str:
    s = _solver(r)
    return (f"The solver converged ({s.get('status')}, {s.get('iterations')} iterations) and the motion passed the "
            f"10× re-check (dynamics residual {float(r.dynamics_residual_max):.2g} N·m).")


def _alternatives(result: Any, head: list[str], row: Callable[[int, dict], list]) -> str:
    """The table of the search's other local optima (``row(k, alternative)``), or a sentence that there is none."""
    alts = [a for a in (result.alternatives or []) if isinstance(a, dict)]
    if not alts:
        return "<p>The global search found no other distinct local optimum.</p>"
    return _table(head, [row(k, a) for k, a in enumerate(alts)])


def _hold_html(r: SolveResult) -> str:
    co = _co_failing(r)
    rows = [[j, f"{tl:.3f}", _seconds(r.joint_endurance_s.get(j)), fmt_failure_condition(r.failure_condition.get(j, math.nan))]
            for j, tl in r.target_load.items()]
    s = r.search or {}
    cover = (f"<p>Global search: {s['postures_evaluated']} postures evaluated, {s.get('candidates_polished')} candidates "
             f"polished.</p>") if "postures_evaluated" in s else ""
    return (f"<p><b>Endurance: {_e(_seconds(r.endurance_time_s))}</b> (re-simulated {_e(_seconds(r.resimulated_endurance_time_s))});"
            f" <b>failing joints: {_e(_joints(co))}</b>.</p>"
            + _table(["fatigue joint", "target load TL", "endurance", "RC(T) − TL"], rows)
            + f"<h2>Alternatives of the global search</h2>{cover}"
            + _alternatives(r, ["alternative (dashed in the posture figure)", "endurance", "failing joints"],
                            lambda k, a: [a.get("label", f"alternative {k + 1}"), _seconds(a.get("endurance_time_s")),
                                          _joints(a.get("failing_joints"))]))


def _switching_html(r: StrategyResult) -> str:
    joints = list(r.phases[0]["target_load"]) if r.phases else []
    rows = [[k + 1, f"{ph['start_s']:.2f}", _seconds(ph["start_s"] + ph["duration_s"])]
            + [f"{ph['target_load'][j]:.3f}" for j in joints] for k, ph in enumerate(r.phases)]
    return (f"<p><b>Endurance: {_e(_seconds(r.endurance_time_s))}</b>; <b>failing joints: {_e(_joints(r.co_failing_joints))}</b>."
            f" The best single posture holds {_e(_seconds(r.single_posture_endurance_s))}: gain {r.gain_s:+.2f} s"
            f" ({r.gain_percent:+.2f} %); switches take {r.transition_s:g} s.</p>"
            + _table(["phase", "start (s)", "end", *[f"TL {j}" for j in joints]], rows)
            + "<h2>Alternatives of the search</h2>"
            + _alternatives(r, ["alternative strategy (from)", "phases", "endurance", "failing joints"],
                            lambda k, a: [a.get("from", f"alternative {k + 1}"), len(a.get("q", [])), _seconds(a.get("endurance_time_s")),
                                          _joints(a.get("failing_joints"))]))


def _workrest_html(r: ScheduleResult) -> str:
    co = _co_failing(r)
    if r.holds_forever:
        outcome = "<b>Cycles to failure: none — the schedule holds forever</b> (its periodic state keeps RC above TL)."
    elif r.failing_joint:
        outcome = (f"<b>Cycles to failure: {r.cycles_completed}</b> whole cycles; the body fails in cycle {r.failure_cycle}"
                   f" at <b>{_e(_seconds(r.endurance_time_s))}</b>; <b>failing joints: {_e(_joints(co))}</b>.")
    else:
        outcome = (f"<b>All {r.cycles_completed} cycles are held</b> (failing joints: none); repeated, the body would fail in"
                   f" cycle {r.failure_cycle} at {_e(_seconds(r.endurance_time_s))}.")
    rows = [[j, ", ".join(f"{float(h['target_load'][j]):.3f}" for h in r.holds), rec.get("failure_cycle") or "—",
             _seconds(rec.get("endurance_time_s"))] for j, rec in r.joints.items()]
    extra = []
    dc = (r.answers or {}).get("sustainable_duty_cycle")
    if isinstance(dc, dict) and isinstance(dc.get("duty_cycle"), (int, float)):
        extra.append(f"Largest sustainable duty cycle at this period: {dc['duty_cycle']:.4f}.")
    mr = (r.answers or {}).get("minimum_rest")
    if isinstance(mr, dict) and isinstance(mr.get("rest_s"), (int, float)):
        extra.append(f"Rest until every joint's RC ≥ {mr.get('fraction'):g}: {_seconds(mr['rest_s'])}.")
    c = r.comparison or {}
    if "endurance_time_s" in c:
        extra.append(f"The continuous-hold optimum in the same schedule: fails in cycle {c.get('failure_cycle') or '—'} at "
                     f"{_seconds(c['endurance_time_s'])}.")
    return (f"<p>Schedule: {_e(schedule_label(r))}; fatigue model {_e(model_label(r))}.</p><p>{outcome}</p>"
            + _table(["fatigue joint", "TL (holds)", "failure cycle", "endurance"], rows)
            + "".join(f"<p>{_e(t)}</p>" for t in extra))


def _cycles_text(n, forever: bool, simulated: int) -> str:
    return f"{n}" if n is not None else "none — no joint ever fails" if forever else f"none within the {simulated} cycles simulated"


def _lift_html(r: LiftResult) -> str:
    forever = bool((r.fatigue or {}).get("holds_forever"))
    ours = [f"cycles to failure (motion fixed): {_cycles_text(r.cycles_to_failure, forever, len(r.cycles or []))}",
            f"endurance: {_seconds(r.endurance_time_s)}", f"failing joints: {_joints(r.failing_joints)}"]
    rp = r.replanned or {}
    if rp:
        n, why = rp.get("cycles_to_failure"), rp.get("stopped_because")
        count = (f"{n} cycles" if n is not None else f"no failure within {len(rp.get('cycles') or [])} cycles"
                 if why == "max_cycles" else "no figure")
        ours.append(f"re-planned as the joints tire: {count} (stopped: {why}"
                    f"{', ' + rp['failing_joint'] if rp.get('failing_joint') else ''})")
    n = r.niosh or {}
    task = n.get("task") or {}
    li, rwl = task.get("lifting_index", n.get("lifting_index")), task.get("rwl_kg", n.get("rwl_kg"))
    niosh = [f"lifting index {_number(li)}", f"RWL {_number(rwl)} kg at the {task.get('at', 'origin')} (governs)"]
    rows = []
    for where, part in (("origin", n), ("destination", n.get("destination"))):
        m = part.get("multipliers") if isinstance(part, dict) else None
        if isinstance(part, dict) and isinstance(m, dict):
            rows.append([where, _number(part.get("rwl_kg")), _number(part.get("lifting_index"))]
                        + [_number(m.get(k), ".3f") for k in ("HM", "VM", "DM", "AM", "FM", "CM")])
    side = _table(["this model (the paper's subject, mean time to one joint's failure)", "NIOSH (Waters et al. 1993, screening)"],
                  [[ours[k] if k < len(ours) else "", niosh[k] if k < len(niosh) else ""] for k in range(max(len(ours), 2))])
    return (f"<p><b>Cycles to failure: {_e(_cycles_text(r.cycles_to_failure, forever, len(r.cycles or [])))}</b>; "
            f"<b>endurance: {_e(_seconds(r.endurance_time_s))}</b>; <b>failing joints: {_e(_joints(r.failing_joints))}</b>; "
            f"<b>NIOSH lifting index: {_e(_number(li))}</b>.</p>" + side
            + _table(["NIOSH at", "RWL (kg)", "LI", "HM", "VM", "DM", "AM", "FM", "CM"], rows))


class Section(NamedTuple):
    """What a report shows of one kind of result."""

    result: type  # the result class
    title: str
    solver_line: Callable[[Any], str]  # how the answer was reached
    body: Callable[[Any], str]  # the numbers (HTML)
    postures: Callable[[Any], Figures]  # the posture or motion figures
    fatigue_figure: Callable[[Any], Any]  # the main figure (:func:`figure_bytes`)
    fatigue_caption: str
    also: tuple[type, ...] = ()  # other result classes its requests give (a hold with ``strategy="switching"``)
    task_line: Callable[[Any], str] = _task_line  # the task as solved


#: report kind → its section
SECTIONS = {
    "hold": Section(SolveResult, "Holding a box", _hold_solver_line, _hold_html, _hold_postures, plot_fatigue,
                    "Fatigue over the hold (exact 3CC): M_R, M_A, M_F, RC and TL per joint; failures marked.", (StrategyResult,)),
    "switching": Section(StrategyResult, "Switching strategy", _switching_solver_line, _switching_html, _switching_postures,
                         plot_strategy, "Each joint's compartments along the strategy, the phases shaded, the TL steps."),
    "workrest": Section(ScheduleResult, "Work–rest schedule", _workrest_solver_line, _workrest_html, _workrest_postures,
                        plot_timeline, "Each joint's compartments over the schedule, rests shaded, the body's failure marked."),
    "lift": Section(LiftResult, "Repetitive lift", _lift_solver_line, _lift_html, _lift_postures, plot_lift_cycles,
                    "Residual capacity RC and fatigued M_F at the end of every cycle (fixed and re-planned motion).",
                    task_line=_lift_task_line),
}
#: the kinds of result a report is written for
KINDS = tuple(SECTIONS)


def _section(result: Any) -> Section:
    """The section of the result's class; a TypeError for any other object."""
    for s in SECTIONS.values():
        if type(result) is s.result:
            return s
    names = [s.result.__name__ for s in SECTIONS.values()]
    raise TypeError(f"expected a {', '.join(names[:-1])} or {names[-1]}, got {type(result).__name__}")


def _one_line(text: Any) -> str:
    return " ".join(str(text).split())


def figure_bytes(result: Any, fmt: str) -> bytes:
    """The main (fatigue) figure of a result, encoded in memory.

    Args:
        result: a SolveResult (hold), StrategyResult (switching), ScheduleResult (work–rest) or LiftResult (lift).
        fmt: ``"png"`` or ``"svg"`` (:data:`FIGURE_FORMATS`).

    Returns:
        The PNG or SVG file's bytes.

    Raises:
        InputError: a format other than png or svg, or a result that is not an answer ("no answer to plot: <message>").
        TypeError: ``result`` is none of the four result classes.
    """
    if not isinstance(fmt, str) or fmt not in FIGURE_FORMATS:
        raise InputError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    section = _section(result)
    if not result.success:
        raise InputError(f"no answer to plot: {_one_line(result.message)}")
    return _encode(section.fatigue_figure(result), fmt)


def _figures_html(result: Any) -> str:
    section = _section(result)
    figs = section.postures(result) + [(section.fatigue_figure(result), section.fatigue_caption)]
    items = "".join(f"<figure>{_inline_svg(fig, k)}<figcaption>{_e(cap)}</figcaption></figure>" for k, (fig, cap) in enumerate(figs))
    return f'<div class="figs">{items}</div>'


def report_html(result: Any, *, kind: str, inputs: dict) -> str:
    """One self-contained, printable HTML page of a result (module docstring).

    Args:
        result: the result of the request (the class must fit ``kind``).
        kind: ``"hold"``, ``"switching"``, ``"workrest"`` or ``"lift"`` (:data:`KINDS`).
        inputs: the request's keys and values (SI units), shown as a table.

    Returns:
        The HTML document: no scripts, no external resources, no date; every text escaped. A result that is
        not an answer gives a page saying "no answer" with its message, without figures or numbers.

    Raises:
        InputError: an unknown kind, a result of another kind, inputs that are not a dict.
        TypeError: ``result`` is none of the four result classes.
    """
    if kind not in KINDS:
        raise InputError(f"report kind must be one of {', '.join(KINDS)}, got {kind!r}")
    section, accepted = _section(result), (SECTIONS[kind].result, *SECTIONS[kind].also)
    if type(result) not in accepted:  # (the exact class: :func:`_section`)
        raise InputError(f"a {kind} report needs a {' or '.join(t.__name__ for t in accepted)}, got {type(result).__name__}")
    if not isinstance(inputs, dict):
        raise InputError(f"inputs must be a dict of the request's keys, got {type(inputs).__name__}")
    title = f"fatigue-posture report: {SECTIONS[kind].title}"
    task = section.task_line(result)
    parts = [f"<h1>{_e(title)}</h1>", "<h2>Inputs</h2>", _inputs_table(inputs)]
    if task:
        parts.append(f"<p>As solved: {_e(task)}.</p>")
    if not result.success:
        parts += ["<h2>Result</h2>", f'<p class="bad">No answer: {_e(_one_line(result.message))}</p>',
                  "<p>The solver did not reach an answer (not converged, infeasible or not confirmed by the exact re-check): "
                  "no figures and no numbers are shown, the last iterate is not an optimum.</p>"]
    else:
        parts += ["<h2>Result</h2>", f'<p class="ok">{_e(section.solver_line(result))}</p>', f"<p>{_e(_one_line(result.message))}</p>",
                  section.body(result), "<h2>Figures</h2>", _figures_html(result)]
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n<title>{_e(title)}</title>\n'
            f"<style>{_STYLE}</style>\n</head>\n<body>\n" + "\n".join(parts) + "\n</body>\n</html>\n")
