"""The human model: a Pinocchio model of a URDF, with joints mapped by name.

The configuration order everywhere is the parameter file's (Table 1); Pinocchio's is its tree traversal (the leg branch first), so
configurations are converted by name (:meth:`HumanModel.to_pinocchio`). Redundancy (Section 2): q3, q4 and q7 sit at the pelvis, so
``(q3 − δ, q4 + δ, q7 + δ)`` moves no body point; compare postures by their absolute segment angles, not by q. A bad URDF is one InputError
line naming the file: the XML is checked first (:func:`read_urdf`), and urdfdom's C++ messages never reach the terminal (fd 2 redirected).
"""

from __future__ import annotations

import math
import os
import sys
import hashlib
import tempfile
import threading
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from collections.abc import Iterable, Iterator, Mapping

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from ..errors import InputError
from ..params import PaperParameters, load_parameters

__all__ = ["HumanModel", "load_model", "read_urdf", "build_pinocchio_model", "captured_native_stderr", "MAX_URDF_BYTES",
           "default_urdf_path", "POINT_FRAMES", "SEGMENT_LINKS", "GLOBAL_JOINTS", "PLANE_AXES", "LATERAL_AXIS"]

#: Indices of the sagittal-plane coordinates (z forward, y up) in a 3-vector (x, y, z).
PLANE_AXES = (2, 1)
#: Index of the lateral axis x (the rotation axis of every revolute joint).
LATERAL_AXIS = 0
#: The three global (floating) joints balanced by the ground reaction.
GLOBAL_JOINTS = ("global_forward", "global_up", "global_rotation")
#: Named points reported by the statics, in this order: name → Pinocchio frame type.
POINT_FRAMES: Mapping[str, str] = MappingProxyType({
    "pelvis": "BODY", "shoulder": "JOINT", "elbow": "JOINT", "wrist": "BODY", "hip": "JOINT", "knee": "JOINT",
    "ankle": "BODY", "ball": "BODY", "toe": "BODY", "heel": "BODY"})
#: Absolute segment angles reported for posture comparison: segment → URDF link.
SEGMENT_LINKS: Mapping[str, str] = MappingProxyType({
    "trunk": "trunk", "upper_arm": "upper_arm", "forearm": "forearm", "thigh": "thigh", "shank": "shank",
    "foot": "hind_foot"})

#: a URDF limit applies when it is tighter than the parameter file's by more than this, rad or m (the exported URDF prints 12 digits)
URDF_LIMIT_TOL = 1e-9
#: largest URDF file read, bytes (the bundled model is 9 kB; a robot's URDF a few hundred kB)
MAX_URDF_BYTES = 32 * 1024 * 1024
_STDERR_LOCK = threading.Lock()

_REPO_URDF = Path(__file__).resolve().parents[3] / "models" / "urdf" / "human2d_10dof.urdf"


def default_urdf_path() -> Path:
    """The bundled URDF: ``models/urdf/human2d_10dof.urdf`` of the source tree. Installed without the source tree, the same file is exported
    from the parameter file into a per-user cache directory (identical content: a test compares the committed file with a fresh export)."""
    if _REPO_URDF.is_file():
        return _REPO_URDF
    from .urdf import urdf_string

    cache = Path.home() / ".cache" / "fatigue-posture" / _REPO_URDF.name
    text = urdf_string()
    if not cache.is_file() or cache.read_text(encoding="utf-8") != text:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(text, encoding="utf-8")
    return cache


@dataclass(frozen=True)
class HumanModel:
    """A Pinocchio model with the project's joint order and named frames.

    Attributes:
        pin_model: the Pinocchio model (gravity set from the parameter file).
        joint_names: configuration order (the parameter file's joint order).
        idx_q: Pinocchio ``q`` index of each joint, in configuration order.
        frame_ids: point name → Pinocchio frame id (see :data:`POINT_FRAMES`).
        segment_frame_ids: segment → Pinocchio frame id of its link.
        contact_frame: frame on which the ground reaction acts (``"ankle"``, on the hind foot).
        wrist_frame: frame at which the box weight acts.
    """

    pin_model: pin.Model
    urdf_path: Path
    params: PaperParameters
    joint_names: tuple[str, ...]
    idx_q: tuple[int, ...]
    frame_ids: Mapping[str, int]
    segment_frame_ids: Mapping[str, int]
    contact_frame: str = "ankle"
    wrist_frame: str = "wrist"
    _index: Mapping[str, int] = field(default_factory=dict, repr=False)

    @property
    def nq(self) -> int:
        return len(self.joint_names)

    @cached_property
    def fingerprint(self) -> str:
        """SHA-256 of everything the model is: Pinocchio's own serialization of it (tree, placements, inertias, limits, gravity),
        the configuration order and frames, and the parameter set (its ``repr``); the key of what :mod:`fatigue_posture.cache` keeps."""
        text = "\n".join((self.pin_model.saveToString(), repr(self.joint_names), repr(self.idx_q), repr(dict(self.frame_ids)),
                          repr(dict(self.segment_frame_ids)), self.contact_frame, self.wrist_frame, repr(self.params)))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def body_mass(self) -> float:
        """Total mass of the URDF's links, kg."""
        return float(sum(inertia.mass for inertia in self.pin_model.inertias))

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector (x, y, z), m/s²."""
        return np.array(self.pin_model.gravity.linear)

    def index(self, joint: str) -> int:
        """Position of ``joint`` in the configuration vector."""
        try:
            return self._index[joint]
        except KeyError:
            raise InputError(f"unknown joint {joint!r}; valid: {', '.join(self.joint_names)}") from None

    def to_pinocchio(self, q: ArrayLike) -> np.ndarray:
        """Configuration in project order → Pinocchio order."""
        out = np.zeros(self.pin_model.nq)
        out[list(self.idx_q)] = np.asarray(q, dtype=float)
        return out

    def from_pinocchio(self, q_pin: ArrayLike) -> np.ndarray:
        """Configuration in Pinocchio order → project order."""
        return np.asarray(q_pin, dtype=float)[list(self.idx_q)]

    def q_dict(self, q: Iterable[float]) -> dict[str, float]:
        """Joint name → value (m or rad)."""
        return {name: float(v) for name, v in zip(self.joint_names, q)}

    def _bounds(self, lower: str, upper: str) -> tuple[np.ndarray, np.ndarray]:
        joints = [self.params.joint(n) for n in self.joint_names]
        return np.array([getattr(j, lower) for j in joints]), np.array([getattr(j, upper) for j in joints])

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint limits in configuration order, rad or m: the tighter of the parameter file's (Table 4) and the URDF's ``<limit>``
        for each bound (:meth:`limit_sources` says which applied)."""
        (lo, hi), (u_lo, u_hi) = self._bounds("lower", "upper"), self.urdf_limits()
        return np.where(u_lo > lo + URDF_LIMIT_TOL, u_lo, lo), np.where(u_hi < hi - URDF_LIMIT_TOL, u_hi, hi)

    def urdf_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The URDF's own ``<limit lower upper>`` in configuration order (±inf where it sets none), rad or m."""
        idx = list(self.idx_q)
        return (np.asarray(self.pin_model.lowerPositionLimit, float)[idx], np.asarray(self.pin_model.upperPositionLimit, float)[idx])

    def limit_sources(self) -> dict[str, dict[str, str]]:
        """Joint → {"lower": source, "upper": source}: ``"urdf"`` where the URDF's limit is the tighter, else ``"table 4"``."""
        (lo, hi), (u_lo, u_hi) = self._bounds("lower", "upper"), self.urdf_limits()
        tol = URDF_LIMIT_TOL
        return {n: {"lower": "urdf" if u_lo[k] > lo[k] + tol else "table 4", "upper": "urdf" if u_hi[k] < hi[k] - tol else "table 4"}
                for k, n in enumerate(self.joint_names)}

    def torque_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Torque limits (Table 5) in configuration order, N·m or N."""
        return self._bounds("torque_lower", "torque_upper")


def _frame_id(model: pin.Model, name: str, kind: str) -> int:
    ftype = getattr(pin.FrameType, kind)
    if not model.existFrame(name, ftype):
        raise InputError(f"URDF has no {kind.lower()} frame {name!r} (needed by the task)")
    return model.getFrameId(name, ftype)


def read_urdf(path: str | Path):
    """The parsed XML of a URDF file (an ``lxml`` element, ``<robot>``), checked before any C++ parser sees it. Refused, with one InputError
    line naming the file: a missing or unreadable file, more than :data:`MAX_URDF_BYTES`, a DTD or entity declaration (a URDF needs none: no
    entity expansion attacks or external entities), malformed XML, a root other than ``<robot>``. The parser fetches nothing from the
    network."""
    from lxml import etree

    path = Path(path)
    if not path.is_file():
        raise InputError(f"URDF file not found: {path}")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_URDF_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read the URDF {path}: {exc.strerror or exc}") from None
    if len(data) > MAX_URDF_BYTES:
        raise InputError(f"URDF {path} is larger than {MAX_URDF_BYTES // 2**20} MB; is it a URDF?")
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise InputError(f"URDF {path} declares a DOCTYPE or entities; a URDF needs none (refused for safety)")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)
    try:
        root = etree.fromstring(data, parser, base_url=str(path))
    except etree.XMLSyntaxError as exc:
        raise InputError(f"URDF {path} is not well-formed XML: {exc.msg}") from None
    if root is None or root.tag != "robot":
        raise InputError(f"URDF {path}: the root element is <{getattr(root, 'tag', '?')}>, a URDF's is <robot>")
    return root


@contextmanager
def captured_native_stderr() -> Iterator[list[str]]:
    """Redirect the process's fd 2 to a temporary file while native code runs; yields a list filled with its lines. C++ libraries (urdfdom,
    Pinocchio, assimp) print to fd 2, beneath Python's ``sys.stderr``. The redirection is process-wide, so it is held by one thread at a
    time and kept short (one parse)."""
    lines: list[str] = []
    with _STDERR_LOCK, tempfile.TemporaryFile() as tmp:
        with suppress(AttributeError, ValueError, OSError):
            sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(ln.strip() for ln in tmp.read().decode("utf-8", "replace").splitlines() if ln.strip())


def build_pinocchio_model(path: str | Path) -> pin.Model:
    """Pinocchio's model of the URDF ``path`` (:func:`read_urdf` first); its C++ messages never reach stderr, and an InputError line
    names the file and the first problem found."""
    path = Path(path)
    read_urdf(path)
    error: BaseException | None = None
    with captured_native_stderr() as lines:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError, OSError) as exc:
            error = exc
    # the first error of urdfdom's output (``Error:   …``), else the exception's first line
    problem = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("Error:")), None)
    if problem is None and error is not None:
        problem = (str(error).strip().splitlines() or [type(error).__name__])[0]
    if problem is not None:
        raise InputError(f"URDF {path} cannot be loaded: {problem}")
    return model


def _check_urdf_limits(path: Path, model: pin.Model, names, idx_q, params: PaperParameters) -> None:
    """A URDF's joint limits are numbers (±inf: none), not inverted, and leave some range inside the parameter file's (Table 4)."""
    lo_all, hi_all = np.asarray(model.lowerPositionLimit, float), np.asarray(model.upperPositionLimit, float)
    for name, i in zip(names, idx_q):
        lo, hi, p = lo_all[i], hi_all[i], params.joint(name)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise InputError(f"URDF {path.name}: joint {name!r} has limits [{lo:g}, {hi:g}]; lower must be <= upper (numbers)")
        if max(lo, p.lower) > min(hi, p.upper):
            raise InputError(f"URDF {path.name}: joint {name!r} limits [{lo:g}, {hi:g}] leave nothing of its range in the parameter file"
                             f" [{p.lower:g}, {p.upper:g}] (Table 4)")


def load_model(urdf_path: str | Path | None = None, params: PaperParameters | None = None) -> HumanModel:
    """Load a URDF (default: the bundled paper model) into a :class:`HumanModel`.

    ``params`` (default: the paper's) give the configuration order; each joint must be a 1-DOF revolute or prismatic joint of the URDF.
    Raises InputError: the URDF is not a readable, well-formed URDF, lacks a joint or frame, or has a joint that is not 1-DOF."""
    params = params or load_parameters()
    path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
    model = build_pinocchio_model(path)
    model.gravity.linear = np.array(params.gravity)
    names = params.joint_names
    idx_q = []
    for name in names:
        if not model.existJointName(name):
            raise InputError(f"URDF {path.name} has no joint {name!r}; its joints: {', '.join(list(model.names)[1:])}")
        jid = model.getJointId(name)
        if model.joints[jid].nq != 1 or model.joints[jid].nv != 1:
            raise InputError(f"joint {name!r} must be 1-DOF revolute or prismatic (got {model.joints[jid].shortname()})")
        idx_q.append(model.joints[jid].idx_q)
    if model.nq != len(names):
        extra = [n for n in list(model.names)[1:] if n not in names]
        raise InputError(f"URDF {path.name} has joints not in the parameter file: {', '.join(extra)}")
    _check_urdf_limits(path, model, names, idx_q, params)
    frame_ids = {n: _frame_id(model, n, kind) for n, kind in POINT_FRAMES.items()}
    seg_ids = {s: _frame_id(model, link, "BODY") for s, link in SEGMENT_LINKS.items()}
    return HumanModel(pin_model=model, urdf_path=path, params=params, joint_names=tuple(names), idx_q=tuple(idx_q),
                      frame_ids=MappingProxyType(frame_ids), segment_frame_ids=MappingProxyType(seg_ids),
                      _index=MappingProxyType({n: i for i, n in enumerate(names)}))
