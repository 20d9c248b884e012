"""The app's web server: a Starlette ASGI application served by uvicorn (``fatigue-posture app``).

Routes (JSON bodies, SI units; infinity is the string ``"inf"``):

* ``GET /``: the page (``static/index.html``); ``/static/app/…`` its script and
  style; ``/static/meshcat/main.min.js`` meshcat's viewer (from the installed
  ``meshcat`` package: nothing is fetched from the network).
* The JSON API, requests keyed like the Python API (:mod:`.requests`), answers
  the CLI's JSON: ``POST /api/solve``, ``/api/max-load``, ``/api/simulate``,
  ``/api/schedule``, ``/api/lift``; the reach map ``POST /api/reach-map`` →
  ``{"job", "total"}``, ``GET /api/jobs/{job}?since=k``, ``DELETE /api/jobs/{job}``;
  ``GET /api/health``.
* The page's own: ``POST /app/run`` (``{"task", "request"}`` → the answer and
  what to draw of it, :func:`.present.view_of`), ``POST /app/scene`` (the 3D
  scene's meshcat commands), ``GET /app/export/{key}/result.json|figure.png|figure.svg|report.html``.

Bad input is HTTP 422 ``{"error": one line, "field": request key}``; a request
a newer one on its channel (header ``X-Channel``) replaced is 409
``{"error", "superseded": true}``; anything else that fails is 500 with one
line. A result without an answer is a normal 200 answer with ``success``
false and its message (the CLI's one line), never drawn as an answer.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json
import threading
import time
from collections import OrderedDict
from pathlib import Path

from ..errors import InputError
from ..io import decode_json, encode_json
from . import engine
from .lanes import Lane, ProcessLane, Superseded
from .requests import RequestError, case_spec, check_keys, reach_grid

__all__ = ["create_app", "AppState", "STATIC_DIR", "meshcat_script_path", "result_key"]

STATIC_DIR = Path(__file__).parent / "static"
#: answers kept for the 3D scene and the exports (least recently used dropped)
KEEP_RESULTS = 64
#: reach-map jobs kept (finished ones dropped first, :meth:`AppState.keep_job`)
KEEP_JOBS = 16
_EXPORTS = {"result.json", "figure.png", "figure.svg", "report.html"}


def meshcat_script_path() -> Path:
    """meshcat's viewer script in the installed package."""
    import meshcat

    return Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"


def result_key(task: str, request: dict) -> str:
    """A stable id of an answer: a hash of its task type and request."""
    text = json.dumps({"task": task, "request": request}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class ReachJob:
    """A reach map being computed: its cells so far and its state."""

    def __init__(self, job_id: int, total: int):
        self.id, self.total = job_id, total
        self.cells: list[dict] = []
        self.state, self.error = "running", None
        self.lock = threading.Lock()

    def on_message(self, kind: str, payload) -> None:
        with self.lock:
            if kind == "cell":
                self.cells.append(payload)
            elif kind == "done":
                self.state = "done"
            elif kind == "cancelled":
                self.state = "cancelled" if self.state == "running" else self.state
            else:
                self.state, self.error = "failed", payload.get("error")

    def to_dict(self, since: int = 0) -> dict:
        with self.lock:
            return {"job": self.id, "state": self.state, "done": len(self.cells), "total": self.total,
                    "since": since, "cells": self.cells[since:], "error": self.error}


class AppState:
    """The server's lanes and kept answers (one per application)."""

    def __init__(self):
        self.quick = Lane("quick")
        self.views = Lane("views")  # what the page draws of an answer
        self.scenes = Lane("scenes")  # the 3D scenes, figures and reports: meshcat and matplotlib off the quick lanes
        self.lift = ProcessLane("lift")
        self.reach = ProcessLane("reach")
        self.results: OrderedDict[str, engine.Computed] = OrderedDict()
        self.pinned: OrderedDict[str, str] = OrderedDict()  # channel → its newest answer's key
        self.jobs: OrderedDict[int, ReachJob] = OrderedDict()
        self.lock = threading.Lock()

    def keep(self, key: str, c: engine.Computed, channel: str | None = None) -> None:
        """Keep an answer for its 3D scene and exports; each channel's newest answer is never the one dropped."""
        with self.lock:
            self.results[key] = c
            self.results.move_to_end(key)
            if channel is not None:
                self.pinned[channel] = key
                self.pinned.move_to_end(channel)
                while len(self.pinned) > KEEP_RESULTS // 2:
                    self.pinned.popitem(last=False)
            held = set(self.pinned.values())
            for old in list(self.results):
                if len(self.results) <= KEEP_RESULTS:
                    break
                if old not in held:
                    del self.results[old]

    def keep_job(self, job: ReachJob) -> None:
        """Keep a reach-map job; past :data:`KEEP_JOBS`, finished ones go first, and a running one dropped is cancelled."""
        with self.lock:
            self.jobs[job.id] = job
            drop = []
            while len(self.jobs) - len(drop) > KEEP_JOBS:
                done = [j for j, v in self.jobs.items() if v.state != "running" and j not in drop]
                drop.append(done[0] if done else next(j for j in self.jobs if j not in drop))
            for j in drop:
                del self.jobs[j]
        for j in drop:
            self.reach.cancel(j)  # nothing happens if it had finished

    def kept(self, key: str) -> engine.Computed:
        with self.lock:
            c = self.results.get(key)
        if c is None:
            raise RequestError(f"no answer {key!r} on this server (it was replaced or the server restarted): solve again", "key")
        return c

    def close(self) -> None:
        for lane in (self.quick, self.views, self.scenes, self.lift, self.reach):
            lane.close()


# ------------------------------------------------------------------ helpers
def _json(payload, status: int = 200):
    from starlette.responses import Response

    return Response(json.dumps(encode_json(payload), allow_nan=False), status_code=status, media_type="application/json")


def _error(exc: BaseException):
    if isinstance(exc, Superseded):
        return _json({"error": "superseded by a newer request", "superseded": True}, 409)
    if isinstance(exc, InputError):
        return _json({"error": str(exc).splitlines()[0], "field": getattr(exc, "field", None)}, 422)
    return _json({"error": f"{type(exc).__name__}: {exc}".splitlines()[0], "field": None}, 500)


def _guarded(endpoint):
    """``endpoint`` with every failure answered as one line of JSON (:func:`_error`)."""
    async def guarded(request):
        try:
            return await endpoint(request)
        except (KeyboardInterrupt, SystemExit, asyncio.CancelledError):
            raise
        except BaseException as exc:  # noqa: BLE001 - every failure is one line of JSON
            return _error(exc)
    return guarded


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


async def _body(request) -> dict:
    raw = await request.body()
    try:
        return json.loads(raw or b"{}", parse_constant=_no_constant)
    except (ValueError, UnicodeDecodeError) as exc:
        raise RequestError(f"the request body is not valid JSON ({str(exc)[:200]})") from None
    except RecursionError:
        raise RequestError("the request body is nested too deeply to be a request") from None


def _seq(request) -> int | None:
    """The page's request number (header ``X-Seq``), None if absent or not a whole number."""
    v = request.headers.get("x-seq", "")
    return int(v) if v.isdigit() and len(v) < 18 else None


async def _quick(state: AppState, request, fn):
    job = state.quick.submit(fn, request.headers.get("x-channel"), _seq(request))
    return await asyncio.wrap_future(job.future)


async def _in_process(lane: ProcessLane, kind: str, body, channel: str | None) -> dict:
    loop = asyncio.get_running_loop()
    fut = loop.create_future()

    def on_message(msg: str, payload) -> None:
        def settle():
            if fut.done():
                return
            if msg == "done":
                fut.set_result(payload)
            elif msg == "cancelled":
                fut.set_exception(Superseded())
            else:
                exc = RequestError(payload["error"], payload.get("field")) if payload.get("status") == 422 else RuntimeError(payload["error"])
                fut.set_exception(Superseded() if payload.get("status") == 409 else exc)
        loop.call_soon_threadsafe(settle)

    lane.submit(kind, body, on_message, channel)
    return await fut


def _lift_computed(done: dict) -> engine.Computed:
    from ..results.lift import LiftResult

    result = LiftResult.from_json_dict(decode_json(done["payload"]), source="lift")
    return engine.Computed("lift", result, done["payload"], done["request"], done["urdf"])


async def _compute(state: AppState, request, task: str, body) -> engine.Computed:
    """Run a page or API request of ``task`` on its lane."""
    if task == "lift":
        if not isinstance(body, dict):
            check_keys(body, "lift")
        done = await _in_process(state.lift, "lift", body, request.headers.get("x-channel"))
        return _lift_computed(done)
    state.lift.cancel_channel(request.headers.get("x-channel"))  # the page moved on from a lift
    return await _quick(state, request, lambda cancelled: engine.run(task, body, cancelled))


def _page_answer(state: AppState, task: str, c: engine.Computed, elapsed_ms: float, channel: str | None = None) -> dict:
    from .present import headline, view_of

    key = result_key(task, c.request)
    state.keep(key, c, channel)
    r = c.result
    ok = c.success
    exports = {f: f"/app/export/{key}/{n}" for f, n in (("json", "result.json"), ("png", "figure.png"), ("svg", "figure.svg"),
                                                        ("report", "report.html"))} if ok else {}
    return {"kind": c.kind, "key": key, "success": ok, "message": getattr(r, "message", ""), "headline": headline(c),
            "elapsed_ms": elapsed_ms, "result": c.payload, "view": view_of(c), "exports": exports}


# ------------------------------------------------------------------ the application
def create_app(state: AppState | None = None):
    """The Starlette application (``state``: its lanes; a new :class:`AppState` by default)."""
    from starlette.applications import Starlette
    from starlette.responses import FileResponse, HTMLResponse, Response
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    state = state or AppState()

    @_guarded
    async def index(request):
        return HTMLResponse((STATIC_DIR / "index.html").read_text(encoding="utf-8"))

    @_guarded
    async def meshcat_js(request):
        return FileResponse(meshcat_script_path(), media_type="application/javascript")

    def api(task: str):
        @_guarded
        async def endpoint(request):
            body = await _body(request)
            c = await _compute(state, request, task, body)
            return _json(c.payload)
        return endpoint

    @_guarded
    async def health(request):
        from .. import __version__

        return _json({"ok": True, "version": __version__})

    @_guarded
    async def page_run(request):
        body = await _body(request)
        if not isinstance(body, dict) or set(body) - {"task", "request"}:
            raise RequestError('the page request is {"task": …, "request": {…}}')
        task = body.get("task", "hold")
        if task not in ("hold", "switching", "workrest", "lift"):
            raise RequestError(f"task must be one of hold, switching, workrest, lift, got {task!r}", "task")
        t0 = time.perf_counter()
        req = body.get("request", {})
        channel = request.headers.get("x-channel")
        if task == "lift":  # the lift comes back from its worker process; its view is drawn here
            c = await _compute(state, request, task, req)
            answer = await asyncio.wrap_future(state.views.submit(
                lambda cancelled: _page_answer(state, task, c, 1000.0 * (time.perf_counter() - t0), channel)).future)
        else:  # solved and drawn in one job of the quick lane: no second hop between threads
            state.lift.cancel_channel(channel)  # the page moved on from a lift

            def job(cancelled):
                c = engine.run(task, req, cancelled)
                return _page_answer(state, task, c, 1000.0 * (time.perf_counter() - t0), channel)
            answer = await _quick(state, request, job)
        return _json(answer)

    @_guarded
    async def page_scene(request):
        from .present import meshcat_commands

        body = await _body(request)
        c = state.kept(str(body.get("key")) if isinstance(body, dict) else "")
        job = state.scenes.submit(lambda cancelled: meshcat_commands(c), request.headers.get("x-channel"))
        return _json({"commands": await asyncio.wrap_future(job.future)})

    @_guarded
    async def export(request):
        from .report import figure_bytes, report_html

        key, name = request.path_params["key"], request.path_params["name"]
        if name not in _EXPORTS:
            raise RequestError(f"unknown export {name!r}; valid: {', '.join(sorted(_EXPORTS))}")
        c = state.kept(key)
        if name == "result.json":
            return Response(json.dumps(c.payload, indent=2) + "\n", media_type="application/json",
                            headers={"Content-Disposition": 'attachment; filename="result.json"'})
        if name == "report.html":
            html = await asyncio.wrap_future(state.scenes.submit(
                lambda cancelled: report_html(c.result, kind=c.kind, inputs=c.request)).future)
            return HTMLResponse(html)
        fmt = name.rsplit(".", 1)[1]
        data = await asyncio.wrap_future(state.scenes.submit(lambda cancelled: figure_bytes(c.result, fmt)).future)
        media = "image/png" if fmt == "png" else "image/svg+xml"
        return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="figure.{fmt}"'})

    @_guarded
    async def reach_start(request):
        body = await _body(request)
        check_keys(body, "reach_map")
        total = len(reach_grid(body))
        case_spec({k: v for k, v in body.items() if k not in ("grid", "wrist")}, with_wrist=False)  # bad values: 422 now
        job = ReachJob(0, total)  # exists before its first cell can arrive
        job.id = state.reach.submit("reach_map", body, job.on_message, request.headers.get("x-channel"))
        state.keep_job(job)
        return _json({"job": job.id, "total": total})

    def _job(request) -> ReachJob:
        try:
            job_id = int(request.path_params["job"])
        except ValueError:
            job_id = -1
        with state.lock:
            job = state.jobs.get(job_id)
        if job is None:
            raise RequestError(f"no reach-map job {request.path_params['job']!r} on this server", "job")
        return job

    @_guarded
    async def job_get(request):
        job = _job(request)
        since = request.query_params.get("since", "0")
        if not since.isdigit():
            raise RequestError(f"since must be a whole number of cells, got {since!r}", "since")
        return _json(job.to_dict(int(since)))

    @_guarded
    async def job_delete(request):
        job = _job(request)
        state.reach.cancel(job.id)
        return _json(job.to_dict(len(job.cells)))

    routes = [
        Route("/", index),
        Route("/static/meshcat/main.min.js", meshcat_js),
        Mount("/static/app", StaticFiles(directory=STATIC_DIR), name="static"),
        Route("/api/health", health),
        Route("/api/solve", api("hold"), methods=["POST"]),
        Route("/api/max-load", api("max_load"), methods=["POST"]),
        Route("/api/simulate", api("simulate"), methods=["POST"]),
        Route("/api/schedule", api("workrest"), methods=["POST"]),
        Route("/api/lift", api("lift"), methods=["POST"]),
        Route("/api/reach-map", reach_start, methods=["POST"]),
        Route("/api/jobs/{job}", job_get, methods=["GET"]),
        Route("/api/jobs/{job}", job_delete, methods=["DELETE"]),
        Route("/app/run", page_run, methods=["POST"]),
        Route("/app/scene", page_scene, methods=["POST"]),
        Route("/app/export/{key}/{name}", export, methods=["GET"]),
    ]
    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        state.close()

    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.fp = state
    return app
