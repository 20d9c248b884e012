"""The per-user cache (fatigue_posture/cache.py): keyed, atomic, never trusted when damaged; statics and endurance tables from it
equal the built ones."""

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from fatigue_posture import cache
from fatigue_posture.body.statics import Statics, build_statics


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv(cache.CACHE_ENV, str(d))
    return d


class Builder:
    """A build that counts its calls."""

    def __init__(self, value=b"payload"):
        self.value, self.calls = value, 0

    def __call__(self):
        self.calls += 1
        return self.value


def cached(kind, key, build, load=bytes):
    return cache.cached(kind, key, build, bytes, load)


def test_built_once_then_read(cache_dir):
    b = Builder()
    assert cached("thing", (1, "a"), b) == b"payload" and b.calls == 1
    assert cached("thing", (1, "a"), b) == b"payload" and b.calls == 1
    assert cached("thing", (2, "a"), b) == b"payload" and b.calls == 2  # another key: another entry
    assert len(list(cache_dir.glob("thing-*.bin"))) == 2


def test_a_code_change_is_another_key(cache_dir, monkeypatch):
    before = cache.entry_path("thing", 1, cache_dir)
    monkeypatch.setattr(cache, "_CODE_VERSION", ["another version"])
    assert cache.entry_path("thing", 1, cache_dir) != before


@pytest.mark.parametrize("damage", ["flip a payload byte", "truncate", "foreign file", "empty", "flip the digest"])
def test_a_damaged_entry_is_rebuilt_never_used(cache_dir, damage):
    b = Builder(b"the true value " * 10)
    cached("thing", 1, b)
    path = cache.entry_path("thing", 1, cache_dir)
    data = bytearray(path.read_bytes())
    if damage == "flip a payload byte":
        data[-5] ^= 0x01
    elif damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "foreign file":
        data = bytearray(b"not a cache file\n" + bytes(data))
    elif damage == "empty":
        data = bytearray()
    else:
        data[len(b"fatigue-posture cache 1\n") + 3] ^= 0x01
    path.write_bytes(bytes(data))
    assert cached("thing", 1, b) == b"the true value " * 10 and b.calls == 2
    assert cached("thing", 1, b) == b"the true value " * 10 and b.calls == 2  # the rebuilt entry replaced the damaged one


def test_an_entry_its_loader_refuses_is_rebuilt(cache_dir):
    b = Builder()
    cached("thing", 1, b)

    def refuse(data):
        raise ValueError("does not fit")

    assert cached("thing", 1, b, load=refuse) == b"payload" and b.calls == 2


def test_off_and_unusable_directories_build_in_memory(tmp_path, monkeypatch):
    b = Builder()
    monkeypatch.setenv(cache.CACHE_ENV, "off")
    assert cache.cache_dir() is None
    cached("thing", 1, b), cached("thing", 1, b)
    assert b.calls == 2
    blocker = tmp_path / "a file"
    blocker.write_text("x")
    monkeypatch.setenv(cache.CACHE_ENV, str(blocker / "cache"))  # under a regular file: cannot be created
    assert cache.cache_dir() is None
    assert cached("thing", 1, b) == b"payload" and b.calls == 3


def test_concurrent_writers_leave_a_sound_entry(cache_dir):
    """Writers racing on one entry while readers read it: every read is the whole value or a rebuild, never a torn file."""
    value = bytes(range(256)) * 4000  # about 1 MB: a write takes long enough to overlap
    path = cache.entry_path("race", 1, cache_dir)
    seen, errors = [], []

    def write():
        for _ in range(20):
            cache._write(path, value)

    def read():
        for _ in range(200):
            got = cache._read(path)
            if got is not None and got != value:
                errors.append(len(got))
            seen.append(got is not None)

    cache_dir.mkdir(parents=True)
    threads = [threading.Thread(target=write) for _ in range(3)] + [threading.Thread(target=read) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert cache._read(path) == value
    assert not list(cache_dir.glob("*.tmp")) and not list(cache_dir.glob(".*"))  # no temporary file left behind


def test_two_processes_build_the_same_entry(cache_dir):
    """Two interpreters filling one cold entry at once both get the value, and the entry left is sound."""
    code = ("import sys; from fatigue_posture import cache\n"
            "v = cache.cached('proc', 1, lambda: b'x' * 3_000_000, bytes, bytes)\n"
            "sys.exit(0 if v == b'x' * 3_000_000 else 1)\n")
    procs = [subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ)) for _ in range(2)]
    assert [p.wait(timeout=60) for p in procs] == [0, 0]
    assert cache._read(cache.entry_path("proc", 1, cache_dir)) == b"x" * 3_000_000


def test_prune_keeps_the_newest(cache_dir):
    cache_dir.mkdir(parents=True)
    for k in range(5):
        p = cache_dir / f"thing-{k}.bin"
        p.write_bytes(b"x")
        os.utime(p, (1000 + k, 1000 + k))
    stale = cache_dir / ".thing-9.bin.abc.tmp"
    stale.write_bytes(b"half")
    os.utime(stale, (1000, 1000))
    assert cache.prune(cache_dir, keep=3) == 3
    assert sorted(p.name for p in cache_dir.iterdir()) == ["thing-2.bin", "thing-3.bin", "thing-4.bin"]


def _evaluations(st: Statics, q) -> list[np.ndarray]:
    out = [np.asarray(v) for v in st.statics(q, 25.5)]
    out += [np.asarray(st.frames(q)), np.asarray(st.segment_angles(q)), np.asarray(st.body_points(q)),
            np.asarray(st.clearance(q, [0.4, 1.0], [0.3, 0.2]))]
    return out


def test_statics_from_the_cache_equal_the_built_ones(cache_dir, model):
    built = build_statics(model, backend="native")  # cold: built and written
    path = next(cache_dir.glob("statics-*.bin"))
    read = build_statics(model, backend="native")  # warm: read
    assert built is not read and set(vars(built)) == set(vars(read))
    for name in ("frame_names", "segment_names", "clearance_entries", "body_mass", "backend"):
        assert getattr(built, name) == getattr(read, name)
    assert np.array_equal(built.clearance_radii, read.clearance_radii)
    for q in np.random.default_rng(3).uniform(-1.0, 1.0, (5, model.nq)):
        assert all(np.array_equal(a, b) for a, b in zip(_evaluations(built, q), _evaluations(read, q)))
    # an entry that parses but holds the wrong function is refused and rebuilt
    saved = json.loads(cache._read(path))
    saved["functions"]["frames"] = saved["functions"]["segment_angles"]
    payload = json.dumps(saved).encode()
    path.write_bytes(b"fatigue-posture cache 1\n" + __import__("hashlib").sha256(payload).hexdigest().encode() + b"\n" + payload)
    again = build_statics(model, backend="native")
    assert np.array_equal(np.asarray(again.frames(np.zeros(model.nq))), np.asarray(built.frames(np.zeros(model.nq))))


def test_a_urdf_that_differs_only_in_its_collision_geometry_gets_its_own_statics(cache_dir, model, tmp_path):
    """Pinocchio's model holds no collision geometry, so the model's fingerprint is the same; the statics' key holds the capsules."""
    from fatigue_posture.body.model import load_model
    text = model.urdf_path.read_text()
    assert text.count('<cylinder radius="0.12"') == 1
    fatter = tmp_path / "fatter.urdf"
    fatter.write_text(text.replace('<cylinder radius="0.12"', '<cylinder radius="0.16"'))
    other = load_model(fatter)
    assert other.fingerprint == model.fingerprint
    first, second = build_statics(model, backend="native"), build_statics(other, backend="native")
    assert len(list(cache_dir.glob("statics-*.bin"))) == 2
    assert 0.12 in first.clearance_radii and 0.12 not in second.clearance_radii and 0.16 in second.clearance_radii
    assert second.clearance.size1_out(0) == second.clearance_radii.size  # its own functions, not the first model's


def test_a_directory_others_can_write_is_not_used(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv(cache.CACHE_ENV, str(shared))
    assert cache.cache_dir() is None
    shared.chmod(0o700)
    assert cache.cache_dir() == shared


def test_the_fingerprint_follows_the_model(model, params):
    from dataclasses import replace
    from fatigue_posture.body.model import load_model
    assert load_model().fingerprint == model.fingerprint
    heavier = replace(params, gravity=(0.0, -9.7, 0.0))
    assert load_model(params=heavier).fingerprint != model.fingerprint


def test_endurance_tables_from_the_cache_equal_the_built_ones(cache_dir, params):
    from fatigue_posture.optimize import batch
    from fatigue_posture.task import Task
    task = Task.from_params(params)
    batch._TABLE_CACHE.clear()
    built = batch.endurance_tables(task, task.fatigue_joints)
    batch._TABLE_CACHE.clear()
    read = batch.endurance_tables(task, task.fatigue_joints)
    assert built is not read and set(built) == set(read) == set(task.fatigue_joints)
    for j in built:
        assert built[j]["limit"] == read[j]["limit"]
        for k in ("above", "log_T", "finite", "below", "rate"):
            assert read[j][k].dtype == built[j][k].dtype and np.array_equal(read[j][k], built[j][k])


@pytest.mark.slow  # three whole solves: about 1.5 s
def test_a_solve_is_the_same_cold_warm_and_without_cache(tmp_path):
    """The whole command, three times: cache empty, cache filled, cache off — the same JSON numbers."""
    out = []
    for setting in (str(tmp_path / "c"), str(tmp_path / "c"), "off"):
        path = tmp_path / f"r{len(out)}.json"
        env = dict(os.environ, **{cache.CACHE_ENV: setting})
        subprocess.run([sys.executable, "-m", "fatigue_posture.cli", "solve", "--json", str(path), "--quiet"], check=True, env=env,
                       capture_output=True)
        r = json.loads(path.read_text())
        out.append((r["endurance_s"], r["q"], r["alternatives"][0]["endurance_s"] if r["alternatives"] else None))
    assert out[0] == out[1] == out[2]
    assert list((tmp_path / "c").glob("statics-*.bin")) and list((tmp_path / "c").glob("endurance-tables-*.bin"))


def test_inverse_dynamics_from_the_cache_equal_the_built_ones(cache_dir, model):
    from fatigue_posture.body.inverse_dynamics import build_inverse_dynamics
    built = build_inverse_dynamics(model, backend="native")
    read = build_inverse_dynamics(model, backend="native")
    assert built is not read and next(cache_dir.glob("inverse-dynamics-*.bin"))
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, qdd = (rng.uniform(-1.0, 1.0, model.nq) for _ in range(3))
        a = [np.asarray(v) for v in built.inverse_dynamics(q, qd, qdd, 15.0)]
        b = [np.asarray(v) for v in read.inverse_dynamics(q, qd, qdd, 15.0)]
        assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_lift_sample_blocks_from_the_cache_equal_the_built_ones(cache_dir, model, statics):
    """The lift's per-sample functions (value, Jacobian, Hessian of a node's rows) read back evaluate bit for bit as built."""
    from fatigue_posture.body.inverse_dynamics import build_inverse_dynamics
    from fatigue_posture.optimize import lift_nlp
    from fatigue_posture.results.motion import lift_feet
    feet = lift_feet(model)
    core = lift_nlp._node_core(model, statics, build_inverse_dynamics(model, backend="native"), feet, True)
    ns = len(feet.free)
    lift_nlp._BLOCKS.clear()
    built = lift_nlp._block_functions(core, ns)
    lift_nlp._BLOCKS.clear()
    read = lift_nlp._block_functions(core, ns)
    assert next(cache_dir.glob("lift-sample-block-*.bin")) and built[0] is not read[0] and read[2] is not None
    rng = np.random.default_rng(11)
    for _ in range(3):
        args = [rng.uniform(-0.5, 0.5, 4 * ns), 0.2, 0.5, 15.0, rng.uniform(0.5, 1.0, built[0].size1_in(4))]
        mu = rng.normal(size=built[0].size1_out(0))
        for a, b in zip(built, read):
            extra = [mu] if a.n_in() > len(args) else []
            assert np.array_equal(np.asarray(a(*args, *extra)), np.asarray(b(*args, *extra)))
