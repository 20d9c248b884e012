"""The app's web server: a Starlette ASGI application served by uvicorn (``fatigue-posture app``).

Routes (JSON bodies, SI units; infinity is the string ``"inf"``): ``GET /`` the page (``static/index.html``; its script and style under
``/static/app/``, meshcat's viewer from the installed package: nothing is fetched from the network); the JSON API (:data:`API_ROUTES`,
requests keyed like the Python API, :mod:`.requests`; the CLI's JSON out); the reach map ``POST /api/reach-map`` → ``{"job", "total"}``,
``GET /api/jobs/{job}?since=k``, ``DELETE /api/jobs/{job}``; ``GET /api/health``; ``POST /api/<route>`` of every other registered analysis
(its request's fields in, ``{"kind", "success", "message", "result"}`` out); the page's own ``POST /app/run`` (``{"task", "request"}`` → the
answer and :func:`.present.view_of`), ``POST /app/scene`` (meshcat commands) and ``GET /app/export/{key}/<name>``.

Bad input is HTTP 422 ``{"error": one line, "field": request key}``; a request that a newer one on its channel (header
``X-Channel``) replaced is 409 ``{"error", "superseded": true}``; anything else that fails is 500 with one line. A
result without an answer is a normal 200 answer with ``success`` false and its message, never drawn as an answer.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hashlib
import json
import threading
import time
from collections import OrderedDict
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from ..io import decode_json, encode_json
from . import engine
from .lanes import Lane, Pool, ProcessLane, Superseded, error_of, quick_job
from .requests import RequestError, reach_request

if TYPE_CHECKING:
    from starlette.applications import Starlette
    from starlette.requests import Request
    from starlette.responses import Response
    from starlette.routing import BaseRoute

    from ..analyses import Analysis

__all__ = ["create_app", "routes", "AppState", "STATIC_DIR", "API_ROUTES", "meshcat_script_path", "result_key"]

Endpoint = Callable[["Request"], Awaitable["Response"]]
STATIC_DIR = Path(__file__).parent / "static"
#: the JSON API's routes of the app's own requests: ``/api/<path>`` → task of :data:`.engine.RUNNERS`
API_ROUTES = {"solve": "hold", "max-load": "max_load", "simulate": "simulate", "schedule": "workrest", "lift": "lift"}
#: answers kept for the 3D scene and the exports (least recently used dropped)
KEEP_RESULTS = 64
#: reach-map jobs kept (finished ones dropped first, :meth:`AppState.keep_job`)
KEEP_JOBS = 16
#: the exports of a kept answer: the page's key → file name
_EXPORTS = {"json": "result.json", "png": "figure.png", "svg": "figure.svg", "report": "report.html"}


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
        self.state: str = "running"
        self.error: str | None = None
        self.lock = threading.Lock()

    def on_message(self, kind: str, payload: Any) -> None:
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
    """The server's lanes and kept answers (one per application); ``quick``: the quick jobs' pool (one process per core by default)."""

    def __init__(self, quick: Lane | None = None) -> None:
        self.quick = quick if quick is not None else Pool("quick")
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
            drop: list[int] = []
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

    def start(self) -> None:
        """Start the quick pool's worker processes (the app's start), so the first solve does not wait for them."""
        self.quick.start()

    def close(self) -> None:
        for lane in (self.quick, self.views, self.scenes, self.lift, self.reach):
            lane.close()


# ------------------------------------------------------------------ helpers
def _json(payload: Any, status: int = 200) -> Response:
    from starlette.responses import Response

    return Response(json.dumps(encode_json(payload), allow_nan=False), status_code=status, media_type="application/json")


def _guarded(endpoint: Endpoint) -> Endpoint:
    """``endpoint`` with every failure answered as one line of JSON (:func:`.lanes.error_of`)."""
    async def guarded(request: Request) -> Response:
        try:
            return await endpoint(request)
        except asyncio.CancelledError:  # the server is stopping (Ctrl-C): the request ends with one line, not a traceback
            return _json({"error": "the app is stopping: this request was not finished"}, 503)
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - every failure is one line of JSON
            payload = error_of(exc)
            status = payload.pop("status")
            return _json(payload, status)
    return guarded


def _no_constant(name: str) -> NoReturn:
    raise ValueError(f"{name} is not a JSON number")


#: the largest request body read, bytes (a request is a few hundred bytes; a subject with fatigue parameters a few kB)
MAX_BODY_BYTES = 1 << 20


async def _body(request: Request) -> Any:
    """The JSON of a request, read only up to :data:`MAX_BODY_BYTES` (413 beyond, before it is parsed or read whole)."""
    too_big = f"the request body is over {MAX_BODY_BYTES} bytes, the largest a request may be"
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > MAX_BODY_BYTES:
        raise RequestError(too_big, status=413)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            raise RequestError(too_big, status=413)
        chunks.append(chunk)
    raw = b"".join(chunks)
    try:
        return json.loads(raw or b"{}", parse_constant=_no_constant)
    except (ValueError, UnicodeDecodeError) as exc:
        raise RequestError(f"the request body is not valid JSON ({str(exc)[:200]})") from None
    except RecursionError:
        raise RequestError("the request body is nested too deeply to be a request") from None


def _state(request: Request) -> AppState:
    return request.app.state.fp


def _channel(request: Request) -> str | None:
    return request.headers.get("x-channel")


def _seq(request: Request) -> int | None:
    """The page's request number (header ``X-Seq``), None if absent or not a whole number."""
    v = request.headers.get("x-seq", "")
    return int(v) if v.isdigit() and len(v) < 18 else None


async def _on(lane: Lane, fn: Callable[[Callable[[], bool]], Any], channel: str | None = None, seq: int | None = None) -> Any:
    """``fn(cancelled)`` run on ``lane``, awaited."""
    return await asyncio.wrap_future(lane.submit(fn, channel, seq).future)


async def _lift(request: Request, body: Any) -> engine.Computed:
    """A lift, run in the lift lane's worker process."""
    from ..results.lift import LiftResult

    loop = asyncio.get_running_loop()
    fut: asyncio.Future[dict] = loop.create_future()

    def on_message(msg: str, payload: Any) -> None:
        def settle() -> None:
            if fut.done():
                return
            if msg == "done":
                fut.set_result(payload)
            elif msg == "cancelled" or payload.get("status") == 409:
                fut.set_exception(Superseded())
            else:  # the worker's one line and status as it answered them (422, 503 over its budget, 500)
                fut.set_exception(RequestError(payload["error"], payload.get("field"), status=payload.get("status", 500)))
        loop.call_soon_threadsafe(settle)

    _state(request).lift.submit("lift", body, on_message, _channel(request))
    done = await fut
    # checked as any lift file is (its motion derived again: about 0.1-0.5 s), off the event loop
    result = await asyncio.to_thread(LiftResult.from_json_dict, decode_json(done["payload"]), source="lift")
    return engine.Computed("lift", result, done["payload"], done["request"], done["urdf"])


async def _answer(request: Request, task: str, body: Any, page: bool = False) -> tuple[engine.Computed, dict | None]:
    """The answer of a request of ``task`` and, for the page, what it draws of it (:func:`.present.drawn`): a lift from its
    worker process (drawn on the views lane); any other solved and drawn in one job of the quick pool (no second hop), the
    channel's lift cancelled."""
    engine.precheck(task, body)  # a bad request is answered before it waits behind others' solves
    if task == "lift":
        from .present import drawn

        c = await _lift(request, body)
        return c, (await _on(_state(request).views, lambda cancelled: drawn(c)) if page else None)
    _state(request).lift.cancel_channel(_channel(request))  # the page moved on from a lift
    return await _on(_state(request).quick, functools.partial(quick_job, task, body, page), _channel(request), _seq(request))


def _page_answer(state: AppState, task: str, c: engine.Computed, drawn: dict, t0: float, channel: str | None = None) -> dict:
    """The page's answer: the result, what to draw of it (``drawn``: :func:`.present.drawn`) and its exports; kept for those."""
    elapsed_ms = 1000.0 * (time.perf_counter() - t0)
    key = result_key(task, c.request)
    state.keep(key, c, channel)
    exports = {f: f"/app/export/{key}/{n}" for f, n in _EXPORTS.items()} if c.success else {}
    return {"kind": c.kind, "key": key, "success": c.success, "message": getattr(c.result, "message", ""), "headline": drawn["headline"],
            "elapsed_ms": elapsed_ms, "result": c.payload, "view": drawn["view"], "exports": exports}


# ------------------------------------------------------------------ the endpoints
@_guarded
async def index(request: Request) -> Response:
    from starlette.responses import HTMLResponse

    return HTMLResponse((STATIC_DIR / "index.html").read_text(encoding="utf-8"))


@_guarded
async def meshcat_js(request: Request) -> Response:
    from starlette.responses import FileResponse

    return FileResponse(meshcat_script_path(), media_type="application/javascript")


@_guarded
async def health(request: Request) -> Response:
    from .. import __version__

    return _json({"ok": True, "version": __version__})


def api(task: str) -> Endpoint:
    """``POST /api/…`` of a task of :data:`.engine.RUNNERS`: the CLI's JSON (a lift from its worker process)."""
    @_guarded
    async def endpoint(request: Request) -> Response:
        c, _ = await _answer(request, task, await _body(request))
        return _json(c.payload)
    return endpoint


def analysis_api(entry: Analysis) -> Endpoint:
    """``POST /api/<route>`` of a registered analysis: its request's fields in (checked), its result's JSON out."""
    @_guarded
    async def endpoint(request: Request) -> Response:
        from starlette.concurrency import run_in_threadpool

        checked = entry.request.from_mapping(await _body(request))  # a FieldError is a 422 naming the field
        result = await run_in_threadpool(entry.run, checked, None, None)
        return _json({"kind": entry.kind, "success": result.success, "message": getattr(result, "message", ""),
                      "result": result.to_json_dict()})
    return endpoint


@_guarded
async def page_run(request: Request) -> Response:
    """``POST /app/run``: ``{"task", "request"}`` → the page's answer (:func:`_page_answer`)."""
    body = await _body(request)
    if not isinstance(body, dict) or set(body) - {"task", "request"}:
        raise RequestError('the page request is {"task": …, "request": {…}}')
    task = body.get("task", "hold")
    if task not in engine.PAGE_KINDS:
        raise RequestError(f"task must be one of {', '.join(engine.PAGE_KINDS)}, got {task!r}", "task")
    t0, state, channel = time.perf_counter(), _state(request), _channel(request)
    c, drawn = await _answer(request, task, body.get("request", {}), page=True)
    assert drawn is not None
    return _json(_page_answer(state, task, c, drawn, t0, channel))


@_guarded
async def page_scene(request: Request) -> Response:
    from .present import meshcat_commands

    body = await _body(request)
    c = _state(request).kept(str(body.get("key")) if isinstance(body, dict) else "")
    return _json({"commands": await _on(_state(request).scenes, lambda cancelled: meshcat_commands(c), _channel(request))})


@_guarded
async def export(request: Request) -> Response:
    """``GET /app/export/{key}/{name}``: a kept answer's JSON, figure (PNG, SVG) or report."""
    from starlette.responses import HTMLResponse, Response

    from .report import figure_bytes, report_html

    key, name = request.path_params["key"], request.path_params["name"]
    if name not in _EXPORTS.values():
        raise RequestError(f"unknown export {name!r}; valid: {', '.join(sorted(_EXPORTS.values()))}")
    state = _state(request)
    c = state.kept(key)
    if name == "result.json":
        return Response(json.dumps(c.payload, indent=2) + "\n", media_type="application/json",
                        headers={"Content-Disposition": 'attachment; filename="result.json"'})
    if name == "report.html":
        return HTMLResponse(await _on(state.scenes, lambda cancelled: report_html(c.result, kind=c.kind, inputs=c.request)))
    fmt = name.rsplit(".", 1)[1]
    data = await _on(state.scenes, lambda cancelled: figure_bytes(c.result, fmt))
    media = "image/png" if fmt == "png" else "image/svg+xml"
    return Response(data, media_type=media, headers={"Content-Disposition": f'attachment; filename="figure.{fmt}"'})


@_guarded
async def reach_start(request: Request) -> Response:
    body = await _body(request)
    total = len(reach_request(body)[0])  # bad values: 422 now
    state = _state(request)
    job = ReachJob(0, total)  # exists before its first cell can arrive
    job.id = state.reach.submit("reach_map", body, job.on_message, _channel(request))
    state.keep_job(job)
    return _json({"job": job.id, "total": total})


def _job(request: Request) -> ReachJob:
    state = _state(request)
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
async def job_get(request: Request) -> Response:
    job = _job(request)
    since = request.query_params.get("since", "0")
    if not since.isdigit():
        raise RequestError(f"since must be a whole number of cells, got {since!r}", "since")
    return _json(job.to_dict(int(since)))


@_guarded
async def job_delete(request: Request) -> Response:
    job = _job(request)
    _state(request).reach.cancel(job.id)
    return _json(job.to_dict(len(job.cells)))


# ------------------------------------------------------------------ the application
def routes() -> list[BaseRoute]:
    """The routes (module docstring); every registered analysis without one of these gets ``POST /api/<route>``."""
    from starlette.routing import Mount, Route
    from starlette.staticfiles import StaticFiles

    from ..analyses import analyses

    out: list[BaseRoute] = [
        Route("/", index),
        Route("/static/meshcat/main.min.js", meshcat_js),
        Mount("/static/app", StaticFiles(directory=STATIC_DIR), name="static"),
        Route("/api/health", health),
        *(Route(f"/api/{path}", api(task), methods=["POST"]) for path, task in API_ROUTES.items()),
        Route("/api/reach-map", reach_start, methods=["POST"]),
        Route("/api/jobs/{job}", job_get, methods=["GET"]),
        Route("/api/jobs/{job}", job_delete, methods=["DELETE"]),
        Route("/app/run", page_run, methods=["POST"]),
        Route("/app/scene", page_scene, methods=["POST"]),
        Route("/app/export/{key}/{name}", export, methods=["GET"]),
    ]
    taken = {getattr(r, "path", None) for r in out}
    for a in analyses().values():  # a registered analysis without a hand-written route gets POST /api/<route>
        path = f"/api/{a.route_name}"
        if path not in taken:
            out.append(Route(path, analysis_api(a), methods=["POST"]))
            taken.add(path)
    return out


def create_app(state: AppState | None = None) -> Starlette:
    """The Starlette application (``state``: its lanes; a new :class:`AppState` by default)."""
    from starlette.applications import Starlette

    fp = state or AppState()

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        fp.start()
        yield
        fp.close()

    app = Starlette(routes=routes(), lifespan=lifespan)
    app.state.fp = fp
    return app
