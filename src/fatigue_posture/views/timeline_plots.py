"""Figures of a work–rest schedule result (:mod:`.figure`: a ``Figure`` returned, written when given a path).

Every curve is exact: each fatigue joint's cycle is ``Schedule.load_phases`` of the result's own target loads (a hold at its ``TL``, a rest
at ``TL = 0``), stepped by :func:`~fatigue_posture.fatigue.timeline.sample_timeline` (curves) or
:func:`~fatigue_posture.fatigue.timeline.simulate_timeline` (outcomes).

* :func:`plot_timeline`: one panel per fatigue joint, ``M_R``, ``M_A``, ``M_F``, ``RC = 1 − M_F`` and the ``TL`` steps over the shown
  cycles, rests shaded grey, each joint's failure (``RC = TL``) a red cross, the body's first failure a red line labelled with its cycle;
  :func:`plot_joint_timeline` one joint's sampled timeline.
* :func:`cycles_vs_duty_cycle` / :func:`plot_cycles_vs_duty_cycle`: cycles to failure against the work fraction ``D`` at the schedule's
  period, the "holds forever" region and the sustainable duty cycle.
* :func:`plot_cycles_vs_box_mass`: cycles and time to failure against the box mass over several results.

Times in s, masses in kg, compartments and loads fractions of maximum torque."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..errors import InputError
from ..fatigue.timeline import LoadPhase, sample_timeline, simulate_timeline
from ..fatigue.workrest import sustainable_duty_cycle
from ..results.schedule import ScheduleResult
from ..schedules import Schedule
from .figure import (RED, task_of, check_figure_path, compartment_curves, failure_cross, finish, first_to_fail, fraction_axes,
                     joint_panels, new_figure, side_legend)
from .study_plots import mark_points

__all__ = ["plot_timeline", "plot_joint_timeline", "cycles_vs_duty_cycle", "plot_cycles_vs_duty_cycle", "plot_cycles_vs_box_mass",
           "joint_phases", "plottable_schedule", "shown_cycles", "model_label", "schedule_label", "CYCLE_CAP", "REST_COLOR"]

#: most cycles :func:`plot_timeline` (and the schedule page) show by default, for readability
CYCLE_CAP = 40
#: most cycles that may be asked for explicitly
MAX_SHOWN_CYCLES = 2000
#: samples per phase of the exact curves (regime switches are added)
N_PER_PHASE = 40
REST_COLOR = "0.87"


def plottable_schedule(result) -> Schedule:
    """The result's :class:`~fatigue_posture.schedules.Schedule`; TypeError/InputError (one line) if it cannot be drawn."""
    if not isinstance(result, ScheduleResult):
        raise TypeError(f"expected a ScheduleResult, got {type(result).__name__}")
    if not result.success:
        raise InputError(f"refusing to plot a schedule without an answer ({result.message})")
    return Schedule.from_dict(result.schedule)


def joint_phases(result: ScheduleResult, joint: str) -> list[LoadPhase]:
    """One joint's cycle: each hold at the result's target load of that joint, rests at ``TL = 0``."""
    sched = Schedule.from_dict(result.schedule)
    if joint not in result.joints:
        raise InputError(f"{joint!r} is not a fatigue joint of this result; valid: {', '.join(result.joints)}")
    return sched.load_phases({i: float(h["target_load"][joint]) for i, h in zip(sched.holds, result.holds)})


def shown_cycles(result: ScheduleResult, cycles: int | None = None) -> tuple[int, str]:
    """The cycles drawn (``cycles``, 1 … 2000) and a note when that is not the whole timeline ("" if it is). The whole timeline ends at the
    body's failure cycle or the schedule's last cycle, whichever is first; by default (``None``) at most :data:`CYCLE_CAP` cycles of it are
    drawn."""
    ends = [c for c in (result.failure_cycle, result.schedule.get("cycles")) if c is not None]
    whole = min(ends) if ends else None  # None: repeated until failure and it never fails
    if cycles is None:
        n = min(whole, CYCLE_CAP) if whole is not None else CYCLE_CAP
    elif isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= MAX_SHOWN_CYCLES:
        raise InputError(f"cycles must be an integer in 1 … {MAX_SHOWN_CYCLES}, got {cycles!r}")
    else:
        n = cycles
    if whole is None:
        return n, f"first {n} cycles shown (it holds forever)"
    return n, (f"first {n} of {whole} cycles shown" if n < whole else "")


def model_label(result: ScheduleResult) -> str:
    """"3cc-r (r = 15, rule: rest)" or "3cc"."""
    rs = sorted({float(rec.get("r", 1.0)) for rec in result.joints.values()})
    if result.model == "3cc" or not rs:
        return result.model
    r = f"r = {rs[0]:g}" if len(rs) == 1 else f"r = {rs[0]:g} … {rs[-1]:g}"
    return f"{result.model} ({r}" + (f", rule: {result.r_rule})" if result.r_rule else ")")


def schedule_label(result: ScheduleResult) -> str:
    """"hold 20 s / rest 10 s (cycle 30 s) × 30" (phases in order; "repeated until failure" without a count)."""
    parts = [f"{ph['kind']} {ph['duration_s']:g} s" for ph in result.schedule["phases"]]
    n = result.schedule.get("cycles")
    count = f"× {n}" if n is not None else "repeated until failure"
    return f"{' / '.join(parts)} (cycle {result.schedule['cycle_s']:g} s) {count}"


def _rest_bands(sched: Schedule, n: int) -> list[tuple[float, float]]:
    """(start, end) of every rest phase in the first ``n`` cycles, s."""
    out, t = [], 0.0
    for _ in range(n):
        for ph in sched.phases:
            if ph.kind == "rest":
                out.append((t, t + ph.duration_s))
            t += ph.duration_s
    return out


def _panel_title(result: ScheduleResult, joint: str, tl: Sequence[float]) -> tuple[str, str]:
    rec, loads = result.joints[joint], ", ".join(f"{v:.3f}" for v in tl)
    t, c = rec["endurance_s"], rec["failure_cycle"]
    n = result.schedule.get("cycles")
    if rec["holds_forever"]:
        what, color = "holds forever", "black"
    elif joint == result.failing_joint:
        what, color = f"fails first, in cycle {c} at {t:.1f} s", RED
    elif joint in result.failing_joints:
        what, color = f"fails with {result.failing_joint}, in cycle {c} at {t:.1f} s", RED
    elif n is not None and c > n:
        what, color = f"{n} cycles held; repeated, fails in cycle {c}", "black"
    else:
        what, color = f"would fail in cycle {c} at {t:.1f} s", "black"
    return f"{joint}: {what}\nTL (holds) = {loads}", color


def _curves(ax, bands, t, MR, MA, MF, TL, tf) -> None:
    """Rest bands, the TL step line, M_R, M_F, RC = 1 − M_F, M_A and the failure cross (at ``tf``, s, if not None)."""
    for k, (a, b) in enumerate(bands):
        ax.axvspan(a, b, color=REST_COLOR, lw=0, zorder=0, gid="rest", label="rest (TL = 0)" if k == 0 else None)
    compartment_curves(ax, {"TL": (t, TL), "MR": (t, MR), "MF": (t, MF), "RC": (t, 1.0 - np.asarray(MF)), "MA": (t, MA)})
    if tf is not None:
        failure_cross(ax, tf, TL[-1], gid="joint_failure")
    fraction_axes(ax)


def plot_joint_timeline(t, MR, MA, MF, TL, failure_time_s, joint: str, title: str, path=None):
    """One joint's sampled timeline (:func:`~fatigue_posture.fatigue.timeline.sample_timeline`: s, fractions; the failure s or None), rest
    bands where ``TL = 0``; the axes' gid is ``joint``. For ``simulate --work-s … --plot``."""
    check_figure_path(path)
    t, TL = np.asarray(t, float), np.asarray(TL, float)
    if t.size < 2 or not np.all(np.isfinite(t)):
        raise InputError("the timeline needs at least two finite sample times")
    edges = np.flatnonzero(np.diff(np.concatenate([[0], (TL == 0.0).astype(int), [0]])))
    bands = [(t[a], t[b - 1]) for a, b in zip(edges[::2], edges[1::2]) if t[b - 1] > t[a]]
    fig = new_figure("fatigue_joint")
    ax = fig.subplots()
    ax.set_gid(joint)
    _curves(ax, bands, t, MR, MA, MF, TL, failure_time_s)
    ax.set_xlim(0.0, t[-1])
    side_legend(ax)
    ax.set_title(title, fontsize=11, loc="left")
    return finish(fig, path)


def plot_timeline(result: ScheduleResult, path=None, *, cycles: int | None = None):
    """Each fatigue joint's compartments over a successful schedule, exact (module docstring). ``cycles``: as :func:`shown_cycles` (the
    title says when that is not the whole timeline).
    Returns: The ``Figure``. Lines carry gids ``"MR"``, ``"MA"``, ``"MF"``, ``"RC"``, ``"TL"``; rest bands ``"rest"``; the body's failure
    line ``"failure"``; each joint's axes the joint's name."""
    check_figure_path(path)
    sched = plottable_schedule(result)
    n, note = shown_cycles(result, cycles)
    joints = first_to_fail(list(result.joints), {j: r["endurance_s"] for j, r in result.joints.items()})
    bands, fig = _rest_bands(sched, n), new_figure("fatigue")
    axes, key, handles = joint_panels(fig, len(joints))
    for ax, joint in zip(axes, joints):
        _timeline_panel(ax, result, joint, bands, n, n * sched.cycle_s)
    if bands:
        handles.append(key.fill_between([], [], color=REST_COLOR, lw=0, label="rest (TL = 0)"))
    handles.append(key.plot([], [], marker="X", ms=10, color=RED, ls="none", label="joint failure: RC = TL")[0])
    handles.append(key.plot([], [], color=RED, ls="-.", lw=1.6, label="the body fails (its first joint)")[0])
    key.legend(handles=handles, loc="upper left", fontsize=10, frameon=False)
    lines = [schedule_label(result), "initial state M_R, M_A, M_F = {:g}, {:g}, {:g}".format(*result.task.initial_state),
             "exact 3CC solution across the phases"]
    key.text(0.0, 0.12, "\n".join(lines), transform=key.transAxes, va="top", fontsize=9.5)
    head = f"Work–rest timeline, {model_label(result)}: {schedule_label(result)}"
    fig.suptitle(f"{head}\n{result.message}" + (f" — {note}" if note else ""), fontsize=12)
    return finish(fig, path)


def _timeline_panel(ax, result: ScheduleResult, joint: str, bands, n: int, t_end: float) -> None:
    """One joint's exact curves over ``n`` cycles (``t_end`` s), the body's failure marked, titled with its outcome."""
    ax.set_gid(joint)
    phases, task = joint_phases(result, joint), result.task
    t, MR, MA, MF, TL, tf = sample_timeline(phases, task.joint_params(joint), tuple(task.initial_state), n, N_PER_PHASE)
    _curves(ax, bands, t, MR, MA, MF, TL, tf)
    T = float(result.endurance_s)
    if result.failing_joint and math.isfinite(T) and T <= t_end * (1 + 1e-12):
        if joint == result.failing_joint:
            ax.axvline(T, color=RED, ls="-.", lw=1.6, zorder=4, gid="failure")
            ax.annotate(f"fails in cycle {result.failure_cycle}\nt = {T:.1f} s", (T, 1.04), xytext=(-4, 0),
                        textcoords="offset points", ha="right", va="top", fontsize=9, color=RED)
        else:
            ax.axvline(T, color="0.45", ls=":", lw=1.2, zorder=4, gid="body_failure")
    ax.set_xlim(0.0, t_end)
    title, color = _panel_title(result, joint, [p.target_load for p in phases if p.kind == "hold"])
    ax.set_title(title, fontsize=10.5, color=color, loc="left")


# ------------------------------------------------------------------ duty cycle
def _one_hold(sched: Schedule) -> None:
    rests = sum(ph.kind == "rest" for ph in sched.phases)
    if len(sched.holds) != 1 or rests > 1:
        raise InputError(f"cycles against duty cycle needs a schedule of one hold and at most one rest; this one has "
                         f"{len(sched.holds)} holds and {rests} rests")


def _fractions(fractions) -> np.ndarray:
    if fractions is None:
        return np.linspace(0.01, 0.99, 60)
    D = np.asarray(fractions, float).reshape(-1)
    if D.size == 0 or not np.all(np.isfinite(D)) or np.any(D <= 0.0) or np.any(D > 1.0):
        raise InputError("fractions must be work fractions in (0, 1] (1: a continuous hold)")
    return np.sort(D)


def _cycle(D: float, TL: float, period: float) -> list[LoadPhase]:
    return [LoadPhase(period, TL)] if D >= 1.0 else [LoadPhase(D * period, TL), LoadPhase((1.0 - D) * period, 0.0, "rest")]


def _sustainable(result: ScheduleResult, tls: Mapping[str, float], period: float) -> tuple[float, str | None, str]:
    """(duty cycle, limiting joint, source): from ``result.answers`` when there, else computed exactly."""
    ans = (result.answers or {}).get("sustainable_duty_cycle")
    if isinstance(ans, Mapping) and isinstance(ans.get("duty_cycle"), (int, float)):
        return float(ans["duty_cycle"]), ans.get("limiting_joint"), "result"
    task = result.task
    per = {j: 1.0 if tl <= 0.0 else 0.0 if tl > 1.0 else
           sustainable_duty_cycle(tl, period, task.joint_params(j), tuple(task.initial_state)).duty_cycle for j, tl in tls.items()}
    j = min(per, key=lambda k: per[k])
    return per[j], j, "computed"


def cycles_vs_duty_cycle(result: ScheduleResult, fractions: Sequence[float] | None = None) -> dict:
    """Cycles to failure of the body against the work fraction at the schedule's period, exact. For each work fraction ``D`` (``fractions``
    in (0, 1], default 60 from 0.01 to 0.99): hold ``D·P`` s at the first hold's target loads, rest ``(1 − D)·P`` s (``P`` the schedule's
    cycle), every joint by :func:`~fatigue_posture.fatigue.timeline.simulate_timeline` repeated until failure; the body fails with its first
    joint. ``result``: a successful one of a schedule of one hold and at most one rest (else InputError).
    Returns: ``{"duty_cycle": D, "failure_cycle": cycle (inf: holds forever), "endurance_s": s (inf), "failing_joint": [joint or None],
    "joints": {joint: {"failure_cycle", "endurance_s"}}, "period_s", "target_load": {joint: TL}, "sustainable_duty_cycle",
    "limiting_joint", "sustainable_source" ("result" or "computed"), "schedule_duty_cycle", "title"}`` (arrays as numpy)."""
    sched = plottable_schedule(result)
    _one_hold(sched)
    D, period, task = _fractions(fractions), sched.cycle_s, result.task
    tls = {j: float(result.holds[0]["target_load"][j]) for j in result.joints}
    per = {j: {"failure_cycle": np.full(D.size, np.inf), "endurance_s": np.full(D.size, np.inf)} for j in tls}
    for j, tl in tls.items():
        p = task.joint_params(j)
        for k, d in enumerate(D):
            jt = simulate_timeline(_cycle(float(d), tl, period), p, task.initial_state, None)
            if not jt.holds_forever:
                per[j]["failure_cycle"][k] = jt.failure_cycle
                per[j]["endurance_s"][k] = jt.endurance_s
    cycles, times, failing = np.full(D.size, np.inf), np.full(D.size, np.inf), []
    for k in range(D.size):
        first = min(tls, key=lambda j: per[j]["endurance_s"][k])
        fails = math.isfinite(per[first]["endurance_s"][k])
        if fails:
            cycles[k], times[k] = per[first]["failure_cycle"][k], per[first]["endurance_s"][k]
        failing.append(first if fails else None)
    d_star, limiting, source = _sustainable(result, tls, period)
    return {"duty_cycle": D, "failure_cycle": cycles, "endurance_s": times, "failing_joint": failing, "joints": per,
            "period_s": period, "target_load": tls, "sustainable_duty_cycle": d_star, "limiting_joint": limiting,
            "sustainable_source": source, "schedule_duty_cycle": sched.work_fraction,
            "title": f"{model_label(result)}, box {result.holds[0]['box_mass_kg']:g} kg, cycle {period:g} s"}


def _log_axis(ax) -> None:
    """A log y axis labelled 1, 2, 5, 10, 20, … (cycle counts read as numbers, not powers of ten)."""
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def plot_cycles_vs_duty_cycle(data_or_result, path=None):
    """Cycles to failure (log) against the duty cycle, from :func:`cycles_vs_duty_cycle` data or a result (its default curve). Points are
    marked by the failing joint; work fractions that hold forever are triangles on the top edge, the region below the sustainable duty cycle
    is shaded (gid ``"forever_region"``, the line ``"sustainable"``), and the schedule's own duty cycle is a dotted line."""
    check_figure_path(path)
    data = cycles_vs_duty_cycle(data_or_result) if isinstance(data_or_result, ScheduleResult) else data_or_result
    if not isinstance(data, Mapping) or "failure_cycle" not in data:
        raise InputError("plot_cycles_vs_duty_cycle takes a ScheduleResult or the data of cycles_vs_duty_cycle")
    D, c = np.asarray(data["duty_cycle"], float), np.asarray(data["failure_cycle"], float)
    fin = np.isfinite(c)
    top = 3.0 * max(float(c[fin].max()) if fin.any() else 1.0, 1.0)
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax, d_star = fig.add_subplot(), data.get("sustainable_duty_cycle")
    if d_star is not None:
        ax.axvspan(0.0, d_star, color="#d8f0d8", lw=0, zorder=0, gid="forever_region", label="holds forever")
        ax.axvline(d_star, color="tab:green", lw=1.8, gid="sustainable",
                   label=f"sustainable duty cycle {d_star:.3f}" + (f" ({data['limiting_joint']})" if data.get("limiting_joint") else ""))
    ax.plot(D[fin], c[fin], "-", color="0.6", lw=1, zorder=1, gid="cycles")
    points = [(d, cyc, None if j is None else [j]) for d, cyc, j in zip(D, c, data["failing_joint"])]
    mark_points(ax, points, top, ms=5, forever=("tab:green", 6), overflow="0.45")
    own = data.get("schedule_duty_cycle")
    if own is not None:
        ax.axvline(own, color="k", ls=":", lw=1.2, gid="schedule", label=f"this schedule, D = {own:.3f}")
    _log_axis(ax)
    ax.set_ylim(0.8, top)
    ax.set_xlim(0.0, 1.0)
    ax.set(xlabel="duty cycle D (work fraction of the cycle)", ylabel="cycles to failure (the body's first joint)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(f"Cycles to failure against duty cycle: {data.get('title', '')}", fontsize=10.5)
    return finish(fig, path)


# ------------------------------------------------------------------ box mass
def _box_mass(r: ScheduleResult) -> float:
    """The first hold's box mass, kg (a result without holds: the schedule's, else its task's; nan if unknown)."""
    if r.holds:
        return float(r.holds[0]["box_mass_kg"])
    first: Mapping = next((ph for ph in r.schedule.get("phases", []) if ph.get("kind") == "hold"), {})
    m = first.get("box_mass_kg")
    if m is None:
        m = task_of(r).get("box_mass_kg")
    return float(m) if isinstance(m, (int, float)) else math.nan


def plot_cycles_vs_box_mass(results: Sequence[ScheduleResult], path=None):
    """Cycles (top) and time (bottom) to failure against the box mass (the first hold's), one result per mass. Results without an answer are
    skipped and listed in a note. Points are marked by the co-failing joints (one joint's marker, or a star for joints failing together);
    held-forever results are triangles on the top edge; the schedule's cycle count, when it has one, is a dotted line."""
    check_figure_path(path)
    results = list(results)
    if not results or not all(isinstance(r, ScheduleResult) for r in results):
        raise InputError("plot_cycles_vs_box_mass takes a non-empty list of ScheduleResult")
    ok = sorted((r for r in results if r.success and r.holds), key=_box_mass)
    bad = [r for r in results if not (r.success and r.holds)]
    if not ok:
        raise InputError("no schedule result with an answer to plot")
    fig = Figure(figsize=(7.5, 6.8), layout="constrained")
    ax_c, ax_t = fig.subplots(2, 1, sharex=True)
    m = np.array([_box_mass(r) for r in ok])
    cyc = np.array([float(r.failure_cycle) if r.failure_cycle is not None else np.inf for r in ok])
    tim = np.array([float(r.endurance_s) for r in ok])
    groups: dict[str, int] = {}
    for ax, y, gid in ((ax_c, cyc, "cycles"), (ax_t, tim, "time")):
        fin = np.isfinite(y)
        top = 3.0 * max(float(y[fin].max()) if fin.any() else 1.0, 1.0)
        ax.plot(m[fin], y[fin], "-", color="0.6", lw=1, zorder=1, gid=gid)
        points = [(x, v, (r.failing_joints or [r.failing_joint]) if math.isfinite(v) else None) for r, x, v in zip(ok, m, y)]
        mark_points(ax, points, top, groups, forever=("tab:green", 7), overflow="0.45")
        _log_axis(ax)
        ax.set_ylim(min(0.8, float(y[fin].min()) / 3) if fin.any() else 0.8, top)
        ax.grid(True, which="both", alpha=0.3)
    shifts = {r.schedule.get("cycles") for r in ok} - {None}
    if len(shifts) == 1:
        (n,) = shifts
        ax_c.axhline(n, color="k", ls=":", lw=1.1, label=f"the schedule's {n} cycles")
    ax_c.set_ylabel("cycles to failure")
    ax_t.set_ylabel("time to failure (s)")
    ax_t.set_xlabel("box mass (kg)")
    ax_c.legend(fontsize=8, loc="upper right")
    if bad:
        masses = ", ".join(f"{_box_mass(r):g} kg" for r in bad)
        ax_t.text(0.01, 0.02, f"skipped {len(bad)} without an answer: {masses}", transform=ax_t.transAxes,
                  fontsize=8, color=RED, va="bottom", gid="skipped")
    fig.suptitle(f"Failure against box mass, {model_label(ok[0])}\n{schedule_label(ok[0])}", fontsize=10.5)
    return finish(fig, path)
