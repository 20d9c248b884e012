"""The hostile catalogue: bad inputs and faults a user can throw at the command line, with the expected verdict.

Each :class:`Case` is one ``fatigue-posture`` invocation (``{tmp}`` in an
argument is the case's scratch directory, prepared by ``setup``), the exit
code a correct tool gives, and optionally a ``check`` of what it wrote or
printed. :func:`classify` turns one run into a verdict:

* ``clean`` — the expected exit code; on failure exactly one line on stderr
  (``fatigue-posture: ...``), no traceback; the check (if any) passes;
* ``traceback`` — a Python traceback or several lines of error output;
* ``silent`` — exit 0 (or another code) where an error was due, or a check
  failing: a wrong answer or lost / mixed data;
* ``hang`` — no exit within the case's time limit.

Used by ``tests/hostile/test_catalogue.py`` (every case must be clean) and by
``scripts/hostile_table.py`` (the table of verdicts, for any checkout).
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable

__all__ = ["Case", "CASES", "classify", "quiet_server", "garbage_server", "run_interrupted"]

PAPER_T_S = 52.2965  # converged endurance of the paper's case (README golden value)


@dataclass
class Case:
    name: str
    argv: list
    expect: int
    category: str
    setup: Callable[[Path, Callable[[list], int]], None] | None = None  # (tmp, cli(argv) -> exit code)
    check: Callable[[Path, str, str], str | None] | None = None
    timeout_s: float = 60.0
    server: str | None = None  # "quiet" or "garbage": a local socket server, its port replaces {port}
    interrupt: tuple | None = None  # (text on stderr to wait for, signal number): sent once the text appears
    notes: str = ""

    def resolved_argv(self, tmp: Path, port: int | None = None) -> list[str]:
        out = []
        for a in self.argv:
            a = str(a).replace("{tmp}", str(tmp))
            if port is not None:
                a = a.replace("{port}", str(port))
            out.append(a)
        return out


# ------------------------------------------------------------------ servers for --scheduler
def _serve(handler) -> tuple[int, Callable[[], None]]:
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    srv.settimeout(0.2)
    stop = threading.Event()
    conns = []

    def loop():
        while not stop.is_set():
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            conns.append(c)
            handler(c)
        srv.close()
        for c in conns:
            c.close()

    threading.Thread(target=loop, daemon=True).start()
    return srv.getsockname()[1], stop.set


def quiet_server():
    """A TCP port that accepts and never answers."""
    return _serve(lambda c: None)


def garbage_server():
    """A TCP port that answers every connection with random bytes."""

    def handler(c):
        try:
            c.sendall(os.urandom(4096))
        except OSError:
            pass

    return _serve(handler)


# ------------------------------------------------------------------ setups
def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


_SMALL_SWEEP = """
name = "{name}"
[solver]
starts = {starts}
[sweep]
workers = 1
[sweep.axes]
task.box_mass_kg = [20.0, 25.5]
"""


def _experiment(name: str = "a", starts: int = 1, extra: str = "") -> str:
    return _SMALL_SWEEP.format(name=name, starts=starts) + extra


_RESULT_CACHE: dict = {}


def _result_json(tmp: Path, cli) -> dict:
    """The paper case's result JSON, solved once per CLI under test."""
    key = id(cli)
    if key not in _RESULT_CACHE:
        path = tmp.parent / "paper_result.json"
        code = cli(["solve", "--json", str(path), "-q"])
        assert code == 0, code
        _RESULT_CACHE[key] = path.read_text()
    return json.loads(_RESULT_CACHE[key])


def _edited_result(edit: Callable[[dict], None]):
    def setup(tmp: Path, cli) -> None:
        d = _result_json(tmp, cli)
        edit(d)
        _write(tmp / "r.json", json.dumps(d))

    return setup


def _set(path: str, value):
    def edit(d):
        keys = path.split(".")
        cur = d
        for k in keys[:-1]:
            cur = cur[k]
        cur[keys[-1]] = value

    return edit


def _delete(path: str):
    def edit(d):
        keys = path.split(".")
        cur = d
        for k in keys[:-1]:
            cur = cur[k]
        del cur[keys[-1]]

    return edit


def _strategy_json(tmp: Path, cli) -> dict:
    """A two-phase switching strategy of the paper's case (small grid), solved once per CLI under test."""
    key = ("strategy", id(cli))
    if key not in _RESULT_CACHE:
        path = tmp.parent / "strategy_result.json"
        code = cli(["solve", "--strategy", "switching", "--phases", "2", "--search-points", "1000", "--json", str(path), "-q"])
        assert code == 0, code
        _RESULT_CACHE[key] = path.read_text()
    return json.loads(_RESULT_CACHE[key])


def _edited_strategy(edit: Callable[[dict], None] | None):
    def setup(tmp: Path, cli) -> None:
        d = _strategy_json(tmp, cli)
        if edit:
            edit(d)
        _write(tmp / "s.json", json.dumps(d))

    return setup


def _scale_failing_load(d):
    d["phases"][0]["target_load"][d["failing_joint"]] *= 1.1


def _timeline_json(path: Path, cycle: int, T: float) -> str | None:
    """The timeline JSON holds the exact answer (cycle and time of failure) and the keys the issue asks for."""
    d = json.loads(path.read_text())
    missing = [k for k in ("cycles_completed", "endurance_s", "failing_joint", "final_state", "model", "r") if k not in d]
    if missing:
        return f"missing {missing}"
    if d["failure_cycle"] != cycle or abs(d["endurance_s"] - T) > 1e-6 * T:
        return f"failure cycle {d['failure_cycle']} at {d['endurance_s']} s, expected {cycle} at {T} s"
    return None


def _rename_joint(d):
    d["q"]["elbowX"] = d["q"].pop("elbow")


def _files(tmp: Path) -> dict:
    return {str(p.relative_to(tmp)): p.read_bytes() for p in sorted(tmp.rglob("*")) if p.is_file()}


def _snapshot(tmp: Path) -> None:
    (tmp.parent / (tmp.name + ".snapshot.json")).write_text(json.dumps({k: v.hex() for k, v in _files(tmp / "out").items()}))


def _unchanged(tmp: Path, out: str, err: str) -> str | None:
    before = json.loads((tmp.parent / (tmp.name + ".snapshot.json")).read_text())
    after = {k: v.hex() for k, v in _files(tmp / "out").items()}
    if before != after:
        changed = sorted(set(before) ^ set(after) | {k for k in before if k in after and before[k] != after[k]})
        return f"files changed by a refused run: {', '.join(changed[:4])}"
    return None


def _run_a_then(second: str):
    """Run experiment A into tmp/out (in this process), snapshot the folder, write experiment B."""

    def setup(tmp: Path, cli) -> None:
        _write(tmp / "a.toml", _experiment("a"))
        code = cli(["run", str(tmp / "a.toml"), "--out", str(tmp / "out"), "--no-plots", "-q"])
        assert code == 0, code
        _write(tmp / "b.toml", second)
        _snapshot(tmp)

    return setup


def _solve_out_then_run(tmp: Path, cli) -> None:
    code = cli(["solve", "--out", str(tmp / "out"), "-q"])
    assert code == 0, code
    _write(tmp / "b.toml", _experiment("b"))
    _snapshot(tmp)


def _summary_T(expected: float, rel: float = 1e-3):
    def check(tmp: Path, out: str, err: str) -> str | None:
        s = json.loads((tmp / "out" / "summary.json").read_text())
        T = s["base_case"]["resimulated_endurance_s"]
        if not (isinstance(T, (int, float)) and abs(T - expected) <= rel * expected):
            return f"base case endurance {T} s, expected {expected} s"
        return None

    return check


def _max_load_answer(lo: float, hi: float):
    def check(tmp: Path, out: str, err: str) -> str | None:
        data = json.loads((tmp / "m.json").read_text())
        r = data[0] if isinstance(data, list) else data
        if not r.get("success"):
            return "no answer"
        if not lo <= r["box_mass_kg"] <= hi:
            return f"mass {r['box_mass_kg']} kg outside [{lo}, {hi}]"
        return None

    return check


_MALFORMED_URDF = "<robot name='x'><link name='a'><inertial></link></robot>"
_LAUGHS = (
    '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">'
    '<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">]><robot name="&lol3;"/>'
)
Q10 = ["0", "0", "0", "0", "0", "-1", "0", "0", "0", "0"]

CASES: list[Case] = [
    # --------------------------------------------------------------- torques
    Case("torques: 9 joint values", ["torques", "--q", *Q10[:9]], 2, "input"),
    Case("torques: NaN angle", ["torques", "--q", *Q10[:9], "nan"], 2, "input"),
    Case("torques: 1e6 rad", ["torques", "--q", *Q10[:5], "1e6", *Q10[6:]], 2, "input"),
    Case("torques: 1e300 kg box", ["torques", "--q", *Q10, "--box-mass-kg", "1e300"], 2, "input"),
    Case("torques: negative box mass", ["torques", "--q", *Q10, "--box-mass-kg", "-1"], 2, "input"),
    Case("torques: missing URDF", ["torques", "--q", *Q10, "--urdf", "{tmp}/none.urdf"], 2, "input"),
    Case("torques: malformed URDF", ["torques", "--q", *Q10, "--urdf", "{tmp}/bad.urdf"], 2, "input",
         setup=lambda t, cli: _write(t / "bad.urdf", _MALFORMED_URDF)),
    Case("torques: billion-laughs URDF", ["torques", "--q", *Q10, "--urdf", "{tmp}/lol.urdf"], 2, "input",
         setup=lambda t, cli: _write(t / "lol.urdf", _LAUGHS)),
    Case("torques: --json into a missing folder", ["torques", "--q", *Q10, "--json", "{tmp}/no/such/t.json"], 2, "input"),
    # --------------------------------------------------------------- simulate
    Case("simulate: unknown joint", ["simulate", "--joint", "hip", "--target-load", "0.5"], 2, "input"),
    Case("simulate: TL 0", ["simulate", "--joint", "elbow", "--target-load", "0"], 2, "input"),
    Case("simulate: TL 1.5", ["simulate", "--joint", "elbow", "--target-load", "1.5"], 2, "input"),
    Case("simulate: TL NaN", ["simulate", "--joint", "elbow", "--target-load", "nan"], 2, "input"),
    Case("simulate: negative end time", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--t-end-s", "-1"], 2, "input"),
    Case("simulate: 1e9 samples", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--samples", "1000000000"], 2, "input"),
    Case("simulate: plot as .txt", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--plot", "{tmp}/p.txt"], 2, "input"),
    Case("simulate: cycles 0", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--cycles", "0"], 2, "input"),
    Case("simulate: 1e12 cycles", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--cycles",
                                   "1000000000000"], 2, "bounds"),
    Case("simulate: NaN work", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "nan"], 2, "input"),
    Case("simulate: inf rest", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--rest-s", "inf"], 2, "input"),
    Case("simulate: r -1", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--r", "-1"], 2, "input"),
    Case("simulate: r NaN", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--r", "nan"], 2, "input"),
    Case("simulate: unknown preset", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--fatigue-preset", "x"], 2, "input"),
    Case("lift: no box mass", ["lift"], 2, "input"),
    Case("lift: NaN box", ["lift", "--box-mass-kg", "nan"], 2, "input"),
    Case("lift: 1e300 kg box", ["lift", "--box-mass-kg", "1e300"], 2, "input"),
    Case("lift: one pick coordinate", ["lift", "--box-mass-kg", "10", "--pick", "0.3"], 2, "input"),
    Case("lift: inf place", ["lift", "--box-mass-kg", "10", "--place", "0.3", "inf"], 2, "input"),
    Case("lift: negative cycle", ["lift", "--box-mass-kg", "10", "--cycle-s", "-6"], 2, "input"),
    Case("lift: 1e12 cycles", ["lift", "--box-mass-kg", "10", "--max-cycles", "1000000000000"], 2, "input"),
    Case("lift: 1e9 intervals", ["lift", "--box-mass-kg", "10", "--intervals", "1000000000"], 2, "input"),
    Case("lift: --json into a missing folder", ["lift", "--box-mass-kg", "10", "--json", "{tmp}/no/such/l.json"], 2, "input"),
    Case("app: port 0", ["app", "--port", "0"], 2, "input"),
    Case("app: port 70000", ["app", "--port", "70000"], 2, "input"),
    Case("app: port not a number", ["app", "--port", "http"], 2, "input"),
    Case("app: busy port", ["app", "--port", "{port}"], 2, "input", server="quiet"),
    Case("app: an address of another machine", ["app", "--host", "192.0.2.1", "--port", "8050"], 2, "input"),
    Case("simulate: r with 3cc", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--fatigue-model", "3cc", "--r", "5"],
         2, "input"),
    Case("simulate: recover 1", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--recover", "1"],
         2, "input"),
    Case("simulate: JSON of a timeline", ["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--rest-s",
                                          "10", "--cycles", "50", "--fatigue-model", "3cc-r", "--json", "{tmp}/s.json"], 0,
         "silent-answer", check=lambda t, out, err: _timeline_json(t / "s.json", 11, 318.6305638233)),
    # --------------------------------------------------------------- schedule
    Case("schedule: no [timeline]", ["schedule", "{tmp}/e.toml"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", "[task]\nbox_mass_kg = 10\n")),
    Case("schedule: rest only", ["schedule", "{tmp}/e.toml"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", '[timeline]\n[[timeline.phase]]\nkind = "rest"\nduration_s = 10\n')),
    Case("schedule: negative duration", ["schedule", "{tmp}/e.toml"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", '[timeline]\n[[timeline.phase]]\nduration_s = -3\n')),
    Case("schedule: rest with a box", ["schedule", "{tmp}/e.toml"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", '[timeline]\n[[timeline.phase]]\nduration_s = 3\n[[timeline.phase]]\n'
                                     'kind = "rest"\nduration_s = 3\nbox_mass_kg = 5\n')),
    Case("schedule: unknown posture joint", ["schedule", "{tmp}/e.toml"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", '[timeline]\n[[timeline.phase]]\nduration_s = 3\nposture_deg = { elbw = 3 }\n')),
    Case("schedule: 1e9 repeats", ["schedule", "{tmp}/e.toml"], 2, "bounds",
         setup=lambda t, cli: _write(t / "e.toml", '[timeline]\nrepeat = 1000000000\n[[timeline.phase]]\nduration_s = 3\n')),
    Case("schedule: --out is a solve folder", ["schedule", "{tmp}/e.toml", "--out", "{tmp}/s"], 2, "data",
         setup=lambda t, cli: (_write(t / "e.toml", '[timeline]\n[[timeline.phase]]\nduration_s = 3\n'),
                               cli(["solve", "--out", str(t / "s"), "-q"]), _snapshot(t)), check=_unchanged),
    # --------------------------------------------------------------- solve
    Case("solve: negative box", ["solve", "--box-mass-kg", "-1"], 2, "input"),
    Case("solve: NaN box", ["solve", "--box-mass-kg", "nan"], 2, "input"),
    Case("solve: 1e300 kg box", ["solve", "--box-mass-kg", "1e300"], 2, "input"),
    Case("solve: box inside the trunk", ["solve", "--wrist", "0", "1.0"], 1, "silent"),
    Case("solve: unreachable wrist", ["solve", "--wrist", "2.5", "2.5"], 1, "input"),
    Case("solve: a wrist 7 m away is a typo", ["solve", "--wrist", "5", "5"], 2, "input"),
    Case("solve: a wrist at 1e307 m", ["solve", "--wrist", "0", "1e307"], 2, "input"),
    Case("solve: too heavy", ["solve", "--box-mass-kg", "200"], 1, "input"),
    Case("solve: -1 starts", ["solve", "--starts", "-1"], 2, "input"),
    Case("solve: 0 starts with the local search", ["solve", "--search", "local", "--starts", "0"], 2, "input"),
    Case("solve: 3 search points", ["solve", "--search-points", "3"], 2, "input"),
    Case("solve: 1e9 search points", ["solve", "--search-points", "1000000000"], 2, "bounds"),
    Case("solve: 1e20 starts", ["solve", "--starts", "100000000000000000000"], 2, "bounds"),
    Case("solve: starts as float text", ["solve", "--starts", "1e20"], 2, "bounds"),
    Case("solve: negative seed", ["solve", "--seed", "-5"], 2, "input"),
    Case("solve: 3000 grid points", ["solve", "--formulation", "paper", "--grid-points", "3000"], 2, "bounds"),
    Case("solve: 1e5 control points", ["solve", "--formulation", "paper", "--control-points", "100000"], 2, "bounds"),
    Case("solve: grid points with converged", ["solve", "--grid-points", "20"], 2, "input"),
    Case("solve: unknown formulation", ["solve", "--formulation", "magic"], 2, "input"),
    Case("solve: --out is a file", ["solve", "--out", "{tmp}/f"], 2, "input", setup=lambda t, cli: _write(t / "f", "x")),
    Case("solve: --json is a folder", ["solve", "--json", "{tmp}"], 2, "input"),
    Case("solve: --out into an experiment folder", ["solve", "--out", "{tmp}/out", "-q"], 2, "data",
         setup=_run_a_then(_experiment("b")), check=_unchanged),
    Case("solve: 0 phases", ["solve", "--strategy", "switching", "--phases", "0"], 2, "input"),
    Case("solve: 99 phases", ["solve", "--strategy", "switching", "--phases", "99"], 2, "bounds"),
    Case("solve: 1e20 phases", ["solve", "--strategy", "switching", "--phases", "100000000000000000000"], 2, "bounds"),
    Case("solve: phases as float text", ["solve", "--strategy", "switching", "--phases", "2.5"], 2, "input"),
    Case("solve: negative transition", ["solve", "--strategy", "switching", "--transition-s", "-1"], 2, "input"),
    Case("solve: NaN transition", ["solve", "--strategy", "switching", "--transition-s", "nan"], 2, "input"),
    Case("solve: 1e9 s transition", ["solve", "--strategy", "switching", "--transition-s", "1e9"], 2, "bounds"),
    Case("solve: --phases without switching", ["solve", "--phases", "3"], 2, "input"),
    Case("solve: --transition-s without switching", ["solve", "--transition-s", "1"], 2, "input"),
    Case("solve: switching with the paper formulation", ["solve", "--strategy", "switching", "--formulation", "paper"], 2, "input"),
    Case("solve: switching with the local search", ["solve", "--strategy", "switching", "--search", "local"], 2, "input"),
    Case("solve: unknown strategy", ["solve", "--strategy", "zigzag"], 2, "input"),
    Case("solve: switching, box inside the trunk", ["solve", "--strategy", "switching", "--wrist", "0", "1.0",
                                                    "--search-points", "1000", "--json", "{tmp}/s.json"], 1, "silent",
         check=lambda t, out, err: "a result was written for no answer" if (t / "s.json").exists() else None),
    # --------------------------------------------------------------- max-load
    Case("max-load: negative time", ["max-load", "--required-endurance-s", "-1"], 2, "input"),
    Case("max-load: zero time", ["max-load", "--required-endurance-s", "0"], 2, "input"),
    Case("max-load: NaN time", ["max-load", "--required-endurance-s", "nan"], 2, "input"),
    Case("max-load: infinite time", ["max-load", "--required-endurance-s", "inf"], 2, "input"),
    Case("max-load: -1 starts", ["max-load", "--required-endurance-s", "60", "--starts", "-1"], 2, "input"),
    Case("max-load: 1e5 s", ["max-load", "--required-endurance-s", "1e5", "--json", "{tmp}/m.json", "-q"], 0, "silent",
         check=_max_load_answer(1.55, 1.63)),
    Case("max-load: 0.01 s", ["max-load", "--required-endurance-s", "0.01", "--json", "{tmp}/m.json", "-q"], 0, "silent",
         check=_max_load_answer(35.0, 45.0)),
    Case("max-load: box inside the trunk", ["max-load", "--required-endurance-s", "60", "--wrist", "0", "1.0"], 1, "silent"),
    # --------------------------------------------------------------- plot / show
    Case("plot: NaN endurance", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "silent",
         setup=_edited_result(_set("endurance_s", float("nan")))),
    Case("plot: negative endurance", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "silent",
         setup=_edited_result(_set("endurance_s", -5.0))),
    Case("plot: unknown joint", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "silent", setup=_edited_result(_rename_joint)),
    Case("plot: unknown formulation", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "silent",
         setup=_edited_result(_set("formulation", "magic"))),
    Case("plot: com null", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "input", setup=_edited_result(_set("com", None))),
    Case("plot: wrist missing", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "input", setup=_edited_result(_delete("inputs.task.wrist_z_m"))),
    Case("plot: not JSON", ["plot", "{tmp}/r.json", "--out", "{tmp}/p"], 2, "input", setup=lambda t, cli: _write(t / "r.json", "{nope")),
    Case("plot: result is a folder", ["plot", "{tmp}", "--out", "{tmp}/p"], 2, "input"),
    Case("show: a switching-strategy result without --html", ["show", "{tmp}/s.json"], 2, "input",
         setup=_edited_strategy(None)),
    Case("plot: strategy endurance edited", ["plot", "{tmp}/s.json", "--out", "{tmp}/p"], 2, "silent",
         setup=_edited_strategy(_set("endurance_s", 99.0))),
    Case("plot: strategy gain edited", ["plot", "{tmp}/s.json", "--out", "{tmp}/p"], 2, "silent",
         setup=_edited_strategy(_set("gain_s", 1000.0))),
    Case("show: strategy phase load edited", ["show", "{tmp}/s.json", "--html", "{tmp}/v.html", "--no-serve"], 2, "silent",
         setup=_edited_strategy(_scale_failing_load)),
    Case("show: strategy without phases", ["show", "{tmp}/s.json", "--html", "{tmp}/v.html", "--no-serve"], 2, "input",
         setup=_edited_strategy(_set("phases", []))),
    Case("show: unknown joint", ["show", "{tmp}/r.json", "--html", "{tmp}/v.html", "--no-serve"], 2, "silent",
         setup=_edited_result(_rename_joint)),
    Case("show: --no-serve without --html", ["show", "--no-serve"], 2, "input"),
    Case("show: port 99999", ["show", "--port", "99999"], 2, "input"),
    # --------------------------------------------------------------- run
    Case("run: missing file", ["run", "{tmp}/none.toml"], 2, "input"),
    Case("run: TOML syntax error", ["run", "{tmp}/e.toml", "--out", "{tmp}/out"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", "name = \n")),
    Case("run: unknown key", ["run", "{tmp}/e.toml", "--out", "{tmp}/out"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", 'name = "x"\n[solver]\nstrats = 2\n')),
    Case("run: range typo stpe", ["run", "{tmp}/e.toml", "--out", "{tmp}/out"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", 'name = "x"\n[sweep.axes]\ntask.box_mass_kg = { start = 1, stop = 2, stpe = 1 }\n'),
         check=lambda t, o, e: None if "stpe" in e else "the message does not name the unknown key 'stpe'"),
    Case("run: 1e8 samples", ["run", "{tmp}/e.toml", "--out", "{tmp}/out"], 2, "bounds",
         setup=lambda t, cli: _write(t / "e.toml", 'name = "x"\n[uncertainty]\nsamples = 100000000\n'), timeout_s=120),
    Case("run: lower-body table {}", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "-q", "--no-plots"], 0, "silent",
         setup=lambda t, cli: _write(t / "e.toml", 'name = "x"\n[task]\nlower_body_reference_deg = {}\n'), check=_summary_T(PAPER_T_S)),
    Case("run: lower-body table with elbow", ["run", "{tmp}/e.toml", "--out", "{tmp}/out"], 2, "silent",
         setup=lambda t, cli: _write(t / "e.toml", 'name = "x"\n[task]\nlower_body_reference_deg = { elbow = 0 }\n')),
    Case("run: seed -5", ["run", "{tmp}/e.toml", "--out", "{tmp}/out"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", 'name = "x"\n[solver]\nseed = -5\n'),
         check=lambda t, o, e: None if "seed" in e else "the message does not name the seed"),
    Case("run: inproc scheduler", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--scheduler", "inproc://x"], 2, "remote",
         setup=lambda t, cli: _write(t / "e.toml", _experiment()), timeout_s=120),
    Case("run: ucx scheduler", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--scheduler", "ucx://127.0.0.1:1"], 2, "remote",
         setup=lambda t, cli: _write(t / "e.toml", _experiment()), timeout_s=120),
    Case("run: refused scheduler port", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--scheduler", "tcp://127.0.0.1:1"], 2, "remote",
         setup=lambda t, cli: _write(t / "e.toml", _experiment()), timeout_s=120),
    Case("run: scheduler that never answers", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--scheduler", "tcp://127.0.0.1:{port}"],
         2, "remote", setup=lambda t, cli: _write(t / "e.toml", _experiment()), server="quiet", timeout_s=120),
    Case("run: garbage scheduler", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--scheduler", "tcp://127.0.0.1:{port}"],
         2, "remote", setup=lambda t, cli: _write(t / "e.toml", _experiment()), server="garbage", timeout_s=120),
    Case("run: 0 workers", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--workers", "0"], 2, "input",
         setup=lambda t, cli: _write(t / "e.toml", _experiment())),
    Case("run: another experiment (same axes) into A's folder", ["run", "{tmp}/b.toml", "--out", "{tmp}/out", "-q"], 2, "data",
         setup=_run_a_then(_experiment("b", extra="[task]\nwrist_z_m = 0.35\n")), check=_unchanged),
    Case("run: A edited (starts 1 -> 2) into A's folder", ["run", "{tmp}/b.toml", "--out", "{tmp}/out", "-q"], 2, "data",
         setup=_run_a_then(_experiment("a", starts=2)), check=_unchanged),
    Case("run: into a solve --out folder", ["run", "{tmp}/b.toml", "--out", "{tmp}/out", "-q"], 2, "data",
         setup=_solve_out_then_run, check=_unchanged),
]


def run_interrupted(cmd: list, case: Case, tmp: Path, env=None) -> tuple:
    """Run ``cmd``, send the case's signal once its text is on stderr; ``(code or None, stdout, stderr)``."""
    marker, sig = case.interrupt
    err_path = tmp / ".stderr"
    with open(err_path, "w") as err:
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True, env=env, cwd=tmp)
        t0 = time.time()
        while marker not in err_path.read_text() and p.poll() is None and time.time() - t0 < case.timeout_s:
            time.sleep(0.02)
        if p.poll() is None:
            p.send_signal(sig)
        try:
            out, _ = p.communicate(timeout=case.timeout_s)
            code = p.returncode
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
            code = None
    return code, out, err_path.read_text()


def _not_written(name: str):
    def check(tmp: Path, out: str, err: str) -> str | None:
        return f"{name} written by an interrupted run" if (tmp / name).exists() else None

    return check


def _no_interrupted_rows(table: str):
    def check(tmp: Path, out: str, err: str) -> str | None:
        path = tmp / "out" / table
        if not path.exists():
            return None
        text = path.read_text()
        if "NonIpopt_Exception_Thrown" in text or "KeyboardInterrupt" in text:
            return f"an interrupted case was stored as a result in {table}"
        if text and not text.endswith("\n"):
            return f"{table} ends with a partial row"
        return None

    return check


_LONG_SWEEP = """
name = "long"
[solver]
starts = 4
[sweep]
workers = 1
[sweep.axes]
task.box_mass_kg = { start = 5.0, stop = 38.0, step = 0.25 }
"""
_LONG_MC = """
name = "mc"
[solver]
starts = 4
[uncertainty]
samples = 400
workers = 1
"""

CASES += [
    Case("Ctrl-C: solve during the starts", ["solve", "--formulation", "paper", "--starts", "12", "-v", "--json", "{tmp}/r.json"], 130,
         "signal", interrupt=("polish 1/13", signal.SIGINT), check=_not_written("r.json")),
    Case("SIGTERM: solve during the starts", ["solve", "--formulation", "paper", "--starts", "12", "-v", "--json", "{tmp}/r.json"], 143,
         "signal", interrupt=("polish 1/13", signal.SIGTERM), check=_not_written("r.json")),
    Case("Ctrl-C: max-load curve", ["max-load", "--required-endurance-s", *[str(t) for t in range(10, 600, 10)], "--starts", "3", "--json", "{tmp}/m.json"],
         130, "signal", interrupt=("max load", signal.SIGINT), check=_not_written("m.json")),
    Case("Ctrl-C: serial sweep", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--no-plots"], 130, "signal",
         setup=lambda t, cli: _write(t / "e.toml", _LONG_SWEEP), interrupt=("[00:01", signal.SIGINT), check=_no_interrupted_rows("sweep.csv")),
    Case("Ctrl-C: serial Monte Carlo", ["run", "{tmp}/e.toml", "--out", "{tmp}/out", "--no-plots"], 130, "signal",
         setup=lambda t, cli: _write(t / "e.toml", _LONG_MC), interrupt=("[00:01", signal.SIGINT), check=_no_interrupted_rows("uncertainty.csv")),
]


_PROGRESS = re.compile(r"^[\w ()-]*:\s+\d+%\|")  # a tqdm progress line ("sweep:  40%|████  | 2/5 [...]")


def classify(case: Case, code: int | None, out: str, err: str, tmp: Path) -> tuple[str, str]:
    """``(verdict, detail)`` of one run (module docstring)."""
    if code is None:
        return "hang", f"no exit within {case.timeout_s:g} s"
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    if "Traceback" in err:
        return "traceback", next((ln for ln in reversed(lines) if ln.strip()), "")
    if code != case.expect:
        return "silent", f"exit {code}, expected {case.expect}" + (f": {lines[-1]}" if lines else "")
    if code != 0:
        errors = [ln for ln in lines if not ln.startswith(("  ", "solving", "writing", "wrote")) and not _PROGRESS.search(ln)]
        if len(errors) != 1 or not errors[0].startswith("fatigue-posture: "):
            return "traceback", f"{len(lines)} lines on stderr: {' | '.join(lines[:3])[:200]}"
    if case.check is not None:
        try:
            problem = case.check(tmp, out, err)
        except Exception as exc:  # noqa: BLE001 - a check that cannot read the output is a failure
            problem = f"check failed: {type(exc).__name__}: {exc}"
        if problem:
            return "silent", problem
    return "clean", (lines[-1] if lines else "")
