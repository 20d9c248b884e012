"""The interactive what-if app in the browser (``fatigue-posture app``), on the library's own engine.

A Starlette ASGI application (:mod:`.server`) served by uvicorn: a page where the box, the wrist, the subject, the fatigue model and the
task are set and the optimal posture, the endurance, the failing joints, the alternatives and the fatigue curves are re-solved on every
change, and a JSON API keyed like the Python API. Requests (:mod:`.requests`) → computations (:mod:`.engine`) on lanes (:mod:`.lanes`) →
what the page draws (:mod:`.present`) and the exports (:mod:`.report`). Without Starlette or uvicorn (a partial install) :func:`require_web`
names the install step.
"""

from __future__ import annotations

import importlib
import logging
import threading
import time
from typing import TYPE_CHECKING

from ..errors import FatiguePostureError

if TYPE_CHECKING:
    import uvicorn

__all__ = ["serve", "AppServer", "require_web", "APP_INSTALL_HINT", "DEFAULT_PORT"]

APP_INSTALL_HINT = "pip install starlette uvicorn (dependencies of fatigue-posture: reinstalling it brings them)"
DEFAULT_PORT = 8050


def require_web() -> None:
    """Raise one line naming the install step when Starlette or uvicorn is missing."""
    try:
        for name in ("starlette", "uvicorn"):
            importlib.import_module(name)
    except ImportError as exc:
        raise FatiguePostureError(f"the app needs Starlette and uvicorn ({exc.name} is missing); "
                                  f"install them: {APP_INSTALL_HINT}") from None


def _server(host: str, port: int) -> uvicorn.Server:
    import uvicorn

    from .server import create_app

    config = uvicorn.Config(create_app(), host=host, port=port, log_level="warning", access_log=False, lifespan="on",
                            timeout_graceful_shutdown=STOP_GRACE_S)
    logging.getLogger("uvicorn.error").addFilter(_stopping_line)
    return uvicorn.Server(config)


#: how long a stopping app lets running requests finish, s; then they are answered 503 (a lift may take minutes)
STOP_GRACE_S = 1


def _stopping_line(record: logging.LogRecord) -> bool:
    """uvicorn's shutdown message in the app's words (its "Cancel N running task(s), timeout graceful shutdown exceeded")."""
    if "timeout graceful shutdown exceeded" in record.getMessage():
        record.msg, record.args, record.levelname = "stopping: running requests answered 503 (not finished)", (), "INFO"
    return True


def serve(host: str = "127.0.0.1", port: int = DEFAULT_PORT) -> None:
    """Serve the app until interrupted (blocking)."""
    require_web()
    _server(host, port).run()


class AppServer:
    """The app served from a background thread (tests, benchmarks, notebooks): ``with AppServer() as s: s.url``."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0):
        require_web()
        self._server = _server(host, port)
        self._thread = threading.Thread(target=self._server.run, name="fatigue-posture-app", daemon=True)
        self.host = host
        self.url = ""

    def start(self, timeout_s: float = 30.0) -> AppServer:
        self._thread.start()
        t0 = time.perf_counter()
        while not self._server.started:
            if not self._thread.is_alive() or time.perf_counter() - t0 > timeout_s:
                raise FatiguePostureError(f"the app server did not start within {timeout_s:g} s")
            time.sleep(0.02)
        port = self._server.servers[0].sockets[0].getsockname()[1]
        self.url = f"http://{self.host}:{port}"
        return self

    def stop(self) -> None:
        self._server.should_exit = True
        self._thread.join(15)

    def __enter__(self) -> AppServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
