"""The app's exports: a result's main figure as PNG or SVG (:func:`figure_bytes`), and a one-page HTML report.

The figures are the command line's views (:data:`SECTIONS`), encoded in memory (Agg, reproducible bytes). The report (:func:`report_html`)
is one self-contained, printable page (no scripts, no external resources, no date): the inputs with units, whether the solver converged, the
endurance (s), the failing joints, the figures as inline SVG, and per kind the search's alternatives, the cycles to failure and the NIOSH
lifting index beside our prediction. A result that is not an answer is never drawn: :func:`figure_bytes` raises, the report says "no answer"
with the message, without figures or numbers. Postures are drawn with the bundled human model (the app's requests carry no URDF).
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path
from collections.abc import Callable
from typing import Any, NamedTuple

from ..errors import InputError
from ..results import SolveResult
from ..results.lift import LiftResult
from ..results.schedule import ScheduleResult
from ..results.strategy import StrategyResult
from ..views.figure import figure_bytes as encode_figure
from ..views.figure import fmt_failure_condition, task_of
from ..views.lift_plots import plot_lift_cycle, plot_lift_cycles
from ..views.plots import plot_fatigue
from ..views.posture_plot import posture_figure
from ..views.schedule_viewer import hold_scene_result, posture_roots
from ..views.strategy_plots import plot_strategy, plot_strategy_postures
from ..views.timeline_plots import model_label, plot_timeline, schedule_label
from ..results.lift import niosh_task
from .present import failing_of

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
#: the report's print style (A4): static/report.css
_STYLE = (Path(__file__).parent / "static" / "report.css").read_text(encoding="utf-8")


Figures = list[tuple[Any, str]]


# ------------------------------------------------------------------ figures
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
    task = task_of(result)
    if "box_mass_kg" not in task:
        return ""
    return (f"box {task['box_mass_kg']:g} kg, wrist at ({task['wrist_z_m']:g}, {task['wrist_y_m']:g}) m, "
            f"fatigue model {task.get('fatigue_model', '3cc')}")


def _lift_task_line(result: LiftResult) -> str:
    """The lift as solved: box, pick and place, cycle, rest, fatigue model."""
    i = result.inputs
    (pz, py), (qz, qy) = i["pick_m"], i["place_m"]
    return (f"box {i['box_mass_kg']:g} kg from ({pz:g}, {py:g}) m to ({qz:g}, {qy:g}) m, {i['cycle_s']:g} s cycles, "
            f"{i['rest_s']:g} s rest, fatigue model {i.get('fatigue_model')}")


# ------------------------------------------------------------------ per kind
def _converged(tail: Callable[[Any], str], iterations: bool = True) -> Callable[[Any], str]:
    """The solver line of a kind: "The solver converged (status, N iterations)" and ``tail(result)``."""
    def line(r: Any) -> str:
        s = r.solver if isinstance(getattr(r, "solver", None), dict) else {}
        its = f", {s.get('iterations')} iterations" if iterations else ""
        return f"The solver converged ({s.get('status')}{its}){tail(r)}."
    return line


def _alternatives(result: Any, name: str, key: str, **more: Callable[[dict], Any]) -> str:
    """The table of the search's other local optima (the column ``name`` shows ``alternative[key]``, then ``more``'s columns,
    the endurance and the failing joints), or a sentence that there is none."""
    alts = [a for a in (result.alternatives or []) if isinstance(a, dict)]
    if not alts:
        return "<p>The global search found no other distinct local optimum.</p>"
    rows = [[a.get(key, f"alternative {k + 1}"), *(f(a) for f in more.values()), _seconds(a.get("endurance_s")),
             _joints(a.get("failing_joints"))] for k, a in enumerate(alts)]
    return _table([name, *more, "endurance", "failing joints"], rows)


def _hold_html(r: SolveResult) -> str:
    rows = [[j, f"{tl:.3f}", _seconds(r.joint_endurance_s.get(j)), fmt_failure_condition(r.failure_condition.get(j, math.nan))]
            for j, tl in r.target_load.items()]
    s = r.search or {}
    cover = (f"<p>Global search: {s['postures_evaluated']} postures evaluated, {s.get('candidates_polished')} candidates "
             f"polished.</p>") if "postures_evaluated" in s else ""
    return (f"<p><b>Endurance: {_e(_seconds(r.endurance_s))}</b> (re-simulated {_e(_seconds(r.resimulated_endurance_s))});"
            f" <b>failing joints: {_e(_joints(failing_of(r)))}</b>.</p>"
            + _table(["fatigue joint", "target load TL", "endurance", "RC(T) − TL"], rows)
            + f"<h2>Alternatives of the global search</h2>{cover}"
            + _alternatives(r, "alternative (dashed in the posture figure)", "label"))


def _switching_html(r: StrategyResult) -> str:
    joints = list(r.phases[0]["target_load"]) if r.phases else []
    rows = [[k + 1, f"{ph['start_s']:.2f}", _seconds(ph["start_s"] + ph["duration_s"])]
            + [f"{ph['target_load'][j]:.3f}" for j in joints] for k, ph in enumerate(r.phases)]
    return (f"<p><b>Endurance: {_e(_seconds(r.endurance_s))}</b>; <b>failing joints: {_e(_joints(r.failing_joints))}</b>."
            f" The best single posture holds {_e(_seconds(r.single_posture_endurance_s))}: gain {r.gain_s:+.2f} s"
            f" ({r.gain_percent:+.2f} %); switches take {r.transition_s:g} s.</p>"
            + _table(["phase", "start (s)", "end", *[f"TL {j}" for j in joints]], rows)
            + "<h2>Alternatives of the search</h2>"
            + _alternatives(r, "alternative strategy (from)", "from", phases=lambda a: len(a.get("q", []))))


def _workrest_html(r: ScheduleResult) -> str:
    co = failing_of(r)
    if r.holds_forever:
        outcome = "<b>Cycles to failure: none — the schedule holds forever</b> (its periodic state keeps RC above TL)."
    elif r.failing_joint:
        outcome = (f"<b>Cycles to failure: {r.cycles_completed}</b> whole cycles; the body fails in cycle {r.failure_cycle}"
                   f" at <b>{_e(_seconds(r.endurance_s))}</b>; <b>failing joints: {_e(_joints(co))}</b>.")
    else:
        outcome = (f"<b>All {r.cycles_completed} cycles are held</b> (failing joints: none); repeated, the body would fail in"
                   f" cycle {r.failure_cycle} at {_e(_seconds(r.endurance_s))}.")
    rows = [[j, ", ".join(f"{float(h['target_load'][j]):.3f}" for h in r.holds), rec.get("failure_cycle") or "—",
             _seconds(rec.get("endurance_s"))] for j, rec in r.joints.items()]
    extra = []
    dc = (r.answers or {}).get("sustainable_duty_cycle")
    if isinstance(dc, dict) and isinstance(dc.get("duty_cycle"), (int, float)):
        extra.append(f"Largest sustainable duty cycle at this period: {dc['duty_cycle']:.4f}.")
    mr = (r.answers or {}).get("minimum_rest")
    if isinstance(mr, dict) and isinstance(mr.get("rest_s"), (int, float)):
        extra.append(f"Rest until every joint's RC ≥ {mr.get('fraction'):g}: {_seconds(mr['rest_s'])}.")
    c = r.comparison or {}
    if "endurance_s" in c:
        extra.append(f"The continuous-hold optimum in the same schedule: fails in cycle {c.get('failure_cycle') or '—'} at "
                     f"{_seconds(c['endurance_s'])}.")
    return (f"<p>Schedule: {_e(schedule_label(r))}; fatigue model {_e(model_label(r))}.</p><p>{outcome}</p>"
            + _table(["fatigue joint", "TL (holds)", "failure cycle", "endurance"], rows)
            + "".join(f"<p>{_e(t)}</p>" for t in extra))


def _cycles_text(n, forever: bool, simulated: int) -> str:
    return f"{n}" if n is not None else "none — no joint ever fails" if forever else f"none within the {simulated} cycles simulated"


def _lift_html(r: LiftResult) -> str:
    cycles = _cycles_text(r.cycles_to_failure, bool((r.fatigue or {}).get("holds_forever")), len(r.cycles or []))
    ours = [f"cycles to failure (motion fixed): {cycles}",
            f"endurance: {_seconds(r.endurance_s)}", f"failing joints: {_joints(r.failing_joints)}"]
    rp = r.replanned or {}
    if rp:
        n, why = rp.get("cycles_to_failure"), rp.get("stopped_because")
        count = (f"{n} cycles" if n is not None else f"no failure within {len(rp.get('cycles') or [])} cycles"
                 if why == "max_cycles" else "no figure")
        ours.append(f"re-planned as the joints tire: {count} (stopped: {why}"
                    f"{', ' + rp['failing_joint'] if rp.get('failing_joint') else ''})")
    n, task = r.niosh or {}, niosh_task(r)
    li = task["lifting_index"]
    niosh = [f"lifting index {_number(li)}", f"RWL {_number(task['rwl_kg'])} kg at the {task['at'] or 'origin'} (governs)"]
    rows = []
    for where, part in (("origin", n), ("destination", n.get("destination"))):
        m = part.get("multipliers") if isinstance(part, dict) else None
        if isinstance(part, dict) and isinstance(m, dict):
            rows.append([where, _number(part.get("rwl_kg")), _number(part.get("lifting_index"))]
                        + [_number(m.get(k), ".3f") for k in ("HM", "VM", "DM", "AM", "FM", "CM")])
    side = _table(["this model (the paper's subject, mean time to one joint's failure)", "NIOSH (Waters et al. 1993, screening)"],
                  [[ours[k] if k < len(ours) else "", niosh[k] if k < len(niosh) else ""] for k in range(max(len(ours), 2))])
    return (f"<p><b>Cycles to failure: {_e(cycles)}</b>; "
            f"<b>endurance: {_e(_seconds(r.endurance_s))}</b>; <b>failing joints: {_e(_joints(r.failing_joints))}</b>; "
            f"<b>NIOSH lifting index: {_e(_number(li))}</b>.</p>" + side
            + _table(["NIOSH at", "RWL (kg)", "LI", "HM", "VM", "DM", "AM", "FM", "CM"], rows))


class Section(NamedTuple):
    """What a report shows of one kind of result."""

    result: type  # the result class
    title: str
    solver_line: Callable[[Any], str]  # how the answer was reached
    body: Callable[[Any], str]  # the numbers (HTML)
    postures: Callable[[Any], Any]  # the posture or motion figure (a list of (figure, caption): several)
    postures_caption: str
    fatigue_figure: Callable[[Any], Any]  # the main figure (:func:`figure_bytes`)
    fatigue_caption: str
    also: tuple[type, ...] = ()  # other result classes its requests give (a hold with ``strategy="switching"``)
    task_line: Callable[[Any], str] = _task_line  # the task as solved


#: report kind → its section
SECTIONS = {
    "hold": Section(SolveResult, "Holding a box",
                    _converged(lambda r: f"; the exact re-simulation agrees within {r.relative_resimulation_error:.1e} (relative)"
                               if math.isfinite(r.relative_resimulation_error) else ""), _hold_html, posture_figure,
                    "The held posture, each fatigue joint's target load; other local optima dashed.", plot_fatigue,
                    "Fatigue over the hold (exact 3CC): M_R, M_A, M_F, RC and TL per joint; failures marked.", (StrategyResult,)),
    "switching": Section(StrategyResult, "Switching strategy", _converged(lambda r: "; the solve_ivp re-simulation gives "
                                                                          f"{_seconds(r.resimulated_endurance_s)}", iterations=False),
                         _switching_html, plot_strategy_postures,
                         "The postures held in turn, each joint's target load (TL).", plot_strategy,
                         "Each joint's compartments along the strategy, the phases shaded, the TL steps."),
    "workrest": Section(ScheduleResult, "Work–rest schedule",
                        lambda r: "Every hold's posture converged (feasible, re-checked) and the timeline was simulated exactly.",
                        _workrest_html, _workrest_postures, "", plot_timeline,
                        "Each joint's compartments over the schedule, rests shaded, the body's failure marked."),
    "lift": Section(LiftResult, "Repetitive lift", _converged(lambda r: " and the motion passed the 10× re-check (dynamics residual "
                                                                    f"{float(r.dynamics_residual_max):.2g} N·m)"),
                    _lift_html, plot_lift_cycle,
                    "The first cycle: joint angles, torques and target loads; the carry shaded.", plot_lift_cycles,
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
    """The main (fatigue) figure of a result of :data:`SECTIONS` as ``fmt`` bytes (:data:`FIGURE_FORMATS`).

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
    postures = section.postures(result)
    figs = (postures if isinstance(postures, list) else [(postures, section.postures_caption)]) + [
        (section.fatigue_figure(result), section.fatigue_caption)]
    items = "".join(f"<figure>{_inline_svg(fig, k)}<figcaption>{_e(cap)}</figcaption></figure>" for k, (fig, cap) in enumerate(figs))
    return f'<div class="figs">{items}</div>'


def report_html(result: Any, *, kind: str, inputs: dict) -> str:
    """One self-contained, printable HTML page of a result (module docstring); every text escaped.

    Args:
        result: the result of the request (the class must fit ``kind``, one of :data:`KINDS`).
        inputs: the request's keys and values (SI units), shown as a table.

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
