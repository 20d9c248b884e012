"""Shared fixtures: the paper's model and its statics, built once per session."""

import atexit
import os
import shutil
import site
import tempfile
from pathlib import Path

import numpy as np
import pytest

from fatigue_posture.body.model import load_model
from fatigue_posture.params import load_parameters
from fatigue_posture.body.statics import build_statics

# each test process has its own per-user cache, empty at its start (never the developer's ~/.cache/fatigue-posture); the subprocesses
# the tests start inherit it
os.environ["FATIGUE_POSTURE_CACHE_DIR"] = _CACHE_DIR = tempfile.mkdtemp(prefix="fatigue-posture-test-cache-")
atexit.register(shutil.rmtree, _CACHE_DIR, True)


@pytest.fixture(scope="session")
def params():
    return load_parameters()


@pytest.fixture(scope="session")
def model():
    return load_model()


@pytest.fixture(scope="session")
def statics(model):
    return build_statics(model, backend="native")


@pytest.fixture(scope="session")
def result(model, statics, params):
    """The paper's case solved with the converged formulation (one start), shared by plot and viewer tests."""
    from fatigue_posture.optimize.endurance import build_problem
    from fatigue_posture.task import Task
    from fatigue_posture.optimize.solve import solve

    r = solve(build_problem(model, statics, "converged"), model, statics, Task.from_params(params))
    assert r.success, r.message
    return r


def random_postures(model, n, seed):
    """``n`` seeded random configurations: revolute joints uniform within Table 4, translations in ±1 m."""
    rng = np.random.default_rng(seed)
    lo, hi = model.limits()
    lo, hi = lo.copy(), hi.copy()
    for name in ("global_forward", "global_up"):
        k = model.index(name)
        lo[k], hi[k] = -1.0, 1.0
    return rng.uniform(lo, hi, size=(n, model.nq))


def ur5_urdf_path() -> Path:
    """UR5 URDF shipped by example-robot-data (site-packages/cmeel.prefix/share/...); never downloaded."""
    rel = Path("cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf")
    for base in site.getsitepackages():
        if (Path(base) / rel).is_file():
            return Path(base) / rel
    pytest.fail("example-robot-data is not installed: pip install example-robot-data")


def _is_end_to_end(item) -> bool:
    return Path(str(item.fspath)).name == "test_end_to_end.py"


#: session fixtures that take tens of seconds to build: every test that needs one (directly or through
#: another fixture) is ``slow``, and under pytest-xdist they all run on one worker, which builds it once
SHARED_EXPENSIVE_FIXTURES = ("lift_result",)


def _group(item) -> str:
    """The pytest-xdist group of a test: the expensive fixture it needs, else its module.

    A module's tests stay on one worker so that its module-scoped fixtures
    (a browser, screenshots, solved results) are built once per run.
    """
    for name in SHARED_EXPENSIVE_FIXTURES:
        if name in item.fixturenames:
            return name
    if item.get_closest_marker("alone"):  # no module fixture to share: a group of its own, so the long ones spread over the workers
        return item.nodeid
    return Path(str(item.fspath)).relative_to(Path(__file__).parent).as_posix()


def pytest_collection_modifyitems(session, config, items):
    """Mark and group the tests (see ``_group``); the expensive groups first, the end-to-end test last.

    Under ``--dist loadgroup`` a group is handed to the first free worker in
    collection order, so the longest group starts first (then the long tests that run ``alone``) and the end-to-end
    test (waiting for the background quick-start job) comes last.
    """
    for item in items:
        group = _group(item)
        item.add_marker(pytest.mark.xdist_group(group))
        if group in SHARED_EXPENSIVE_FIXTURES:
            item.add_marker(pytest.mark.slow)
    items.sort(key=lambda item: (_group(item) not in SHARED_EXPENSIVE_FIXTURES, not item.get_closest_marker("alone"),
                                 _is_end_to_end(item)))


def _is_xdist_worker(config) -> bool:
    return hasattr(config, "workerinput")


class _XdistController:
    """Under pytest-xdist the controller runs the quick-start job; the worker that draws the test waits for it."""

    def __init__(self):
        import tempfile

        self.base = Path(tempfile.mkdtemp(prefix="fatigue-posture-quickstart-"))
        self.started = False

    def pytest_configure_node(self, node):
        node.workerinput["fp_quickstart_dir"] = str(self.base)

    def pytest_xdist_node_collection_finished(self, node, ids):
        if not self.started and any("test_end_to_end.py::" in i for i in ids):
            import quickstart_job

            quickstart_job.start(self.base)
            self.started = True


def pytest_configure(config):
    if config.pluginmanager.hasplugin("xdist") and getattr(config.option, "numprocesses", None) and not _is_xdist_worker(config):
        config.pluginmanager.register(_XdistController(), "fp_xdist_controller")
    elif _is_xdist_worker(config) and "fp_quickstart_dir" in config.workerinput:
        import quickstart_job

        quickstart_job.attach(Path(config.workerinput["fp_quickstart_dir"]))


def pytest_collection_finish(session):
    """Serial run: start the README's quick-start command in the background when test_end_to_end will run."""
    if _is_xdist_worker(session.config):
        return
    if any(_is_end_to_end(item) for item in session.items):
        import quickstart_job

        quickstart_job.start()


def pytest_sessionfinish(session, exitstatus):
    import shutil
    import sys

    if "quickstart_job" in sys.modules:
        sys.modules["quickstart_job"].cleanup()
    controller = session.config.pluginmanager.get_plugin("fp_xdist_controller")
    if controller is not None:
        shutil.rmtree(controller.base, ignore_errors=True)


#: collocation intervals per phase of the shared lift: the smallest grid whose lifts pass the 10x re-check
LIFT_INTERVALS = 8


@pytest.fixture(scope="session")
def lift_task():
    from fatigue_posture.lifting import LiftTask

    return LiftTask(box_mass_kg=20.0, intervals=LIFT_INTERVALS)


@pytest.fixture(scope="session")
def lift_result(lift_task):
    """One real lift (20 kg, knuckle height to a 1.0 m shelf, 6 s) with 3 re-planned cycles, shared by the lift tests."""
    from fatigue_posture.optimize.lift import solve_lift
    from fatigue_posture.optimize.session import session_for

    r = solve_lift(session_for(), lift_task, replan=True, replan_cycles=3)
    assert r.success, r.message
    return r


# ------------------------------------------------------------------ the app
#: keys of a result that are wall-clock timings (differ between two runs of the same inputs)
TIMING_KEYS = {"wall_time_s", "total_time_s", "grid_time_s", "times_s", "elapsed_ms", "time_s", "build_time_s", "solve_time_s"}


def without_timings(obj):
    """A copy of a JSON result without its wall-clock timings (for comparing two runs of the same inputs)."""
    if isinstance(obj, dict):
        return {k: without_timings(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [without_timings(v) for v in obj]
    return obj


@pytest.fixture(scope="session")
def app_server():
    """The app served from a background thread on a free loopback port, shared by the app's tests."""
    from fatigue_posture.app import AppServer

    server = AppServer().start()
    yield server
    server.stop()
