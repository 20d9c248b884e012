"""A box-carrying task, and the exact re-check of a posture for it.

:class:`Task` holds everything a solve needs besides the body (box, wrist, fatigue model and parameters, initial state, the lower-body
ranges of Eq. 36–38, the foot support); its defaults are the paper's (Sections 4.3.3–4.3.11). :func:`recheck_posture` is the one re-check
shared by every answer (solve, max-load): the posture's statics are re-evaluated, each fatigue joint's target load (Eq. 14) formed and the
joint re-simulated with the exact 3CC simulator, independently of the optimizer's expressions; the body–box clearance is measured exactly
(segment to rectangle) with numeric Pinocchio kinematics.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any
from collections.abc import Mapping, Sequence

from .errors import InputError, shown
from .legacy import upgraded
from .limits import MAX_FATIGUE_RATE_PER_S, MAX_MASS_KG, MAX_REST_MULTIPLIER, WRIST_RANGE_M, is_finite_number, range_problem
from .fatigue.models import DEFAULT_FATIGUE_MODEL, get_fatigue_model
from .params import PaperParameters, load_parameters

__all__ = ["Task", "PostureCheck", "recheck_posture", "resimulate", "co_failing", "CO_FAILING_REL", "CLEARANCE_TOL_M"]

#: joints failing within this relative margin of the first are reported as failing together
CO_FAILING_REL = 1e-4
#: penetration of the box accepted by the re-check, m: the clearance constraint's sampling error
#: (0.5 mm, :data:`fatigue_posture.body.clearance.SAMPLING_ERROR_M`) plus the solver tolerance
CLEARANCE_TOL_M = 5e-4 + 1e-6
_TL_MIN = 1e-12  # smallest target load passed to the exact simulator (an unloaded joint holds forever)


@dataclass(frozen=True)
class Task:
    """One box-carrying task (defaults: the paper's, Sections 4.3.3–4.3.11).

    Attributes:
        box_mass_kg: box mass, kg.
        wrist_z_m, wrist_y_m: wrist (box) position, forward and up, m.
        fatigue: joint → {parameter: value} for the joints whose fatigue is modelled (default Table 3: spine,
            shoulder, elbow, knee, ankle with ``F``, ``R`` in 1/s); the names are the model's ``joint_parameters``.
        L_D, L_R: 3CC development and relaxation factors, 1/s.
        initial_state: (M_R, M_A, M_F) at t = 0 for every fatigue joint.
        lower_body_reference: joint → reference angle of Eq. 36–38, rad.
        lower_body_half_range: half width of the Eq. 36–38 ranges, rad.
        support: (heel z, toe z) of the support segment, m.
        coupled_failure_tolerance: ε of Eq. 39.
        fatigue_model: name in :data:`fatigue_posture.fatigue.FATIGUE_MODELS`.
        box_size_m: (depth forward, height) of the box, m: a level rectangle centred at the wrist that every body segment but the arm must
            stay out of (0, 0: a point). Default: the parameter file's (the paper gives none), also for results stored without it.
    """

    box_mass_kg: float
    wrist_z_m: float
    wrist_y_m: float
    fatigue: Mapping[str, Mapping[str, float]]
    L_D: float
    L_R: float
    initial_state: tuple[float, float, float]
    lower_body_reference: Mapping[str, float]
    lower_body_half_range: float
    support: tuple[float, float]
    coupled_failure_tolerance: float
    fatigue_model: str = DEFAULT_FATIGUE_MODEL
    box_size_m: tuple[float, float] = field(default_factory=lambda: load_parameters().task.box_size)

    @classmethod
    def from_params(cls, params: PaperParameters, **overrides) -> Task:
        """The paper's task from the parameter file; keyword overrides replace fields."""
        t = params.task
        paper: dict[str, Any] = dict(
            box_mass_kg=t.box_mass_kg, wrist_z_m=t.wrist_z_m, wrist_y_m=t.wrist_y_m, L_D=params.fatigue.L_D, L_R=params.fatigue.L_R,
            fatigue={n: {"F": v.F, "R": v.R} for n, v in params.fatigue.joints.items()},
            initial_state=(t.initial_MR, t.initial_MA, t.initial_MF), lower_body_reference=dict(t.lower_body_reference),
            lower_body_half_range=t.lower_body_half_range, support=(params.foot.heel_z, params.foot.toe_z),
            coupled_failure_tolerance=t.coupled_failure_tolerance, box_size_m=t.box_size)
        return cls(**(paper | overrides))

    @classmethod
    def from_dict(cls, data: Mapping) -> Task:
        """Inverse of :meth:`to_dict` (as stored in a result's ``inputs["task"]``; the names of 0.2.0 and before still read)."""
        d = upgraded(dict(data))
        # results written before the named parameters stored (F, R) pairs
        d["fatigue"] = {k: ({"F": v[0], "R": v[1]} if isinstance(v, (list, tuple)) else dict(v)) for k, v in d["fatigue"].items()}
        d.update(initial_state=tuple(d["initial_state"]), support=tuple(d["support"]), lower_body_reference=dict(d["lower_body_reference"]))
        if "box_size_m" in d:  # results written before the box size load with the default
            d["box_size_m"] = tuple(d["box_size_m"]) if isinstance(d["box_size_m"], (list, tuple)) else d["box_size_m"]
        try:
            return cls(**d)
        except TypeError as exc:
            raise InputError(f"not a task: {exc}") from None

    def to_dict(self) -> dict:
        """Plain JSON-able dict (inverse: :meth:`from_dict`)."""
        d = asdict(self)
        d.update(fatigue={k: dict(v) for k, v in self.fatigue.items()}, lower_body_reference=dict(self.lower_body_reference),
                 initial_state=list(self.initial_state), support=list(self.support), box_size_m=list(self.box_size_m))
        return d

    @property
    def fatigue_joints(self) -> tuple[str, ...]:
        return tuple(self.fatigue)

    @property
    def model(self):
        """The :class:`~fatigue_posture.fatigue.FatigueModel` of this task."""
        return get_fatigue_model(self.fatigue_model)

    def joint_params(self, joint: str):
        """Numeric fatigue parameters of ``joint`` (with the shared ``L_D``, ``L_R``)."""
        if joint not in self.fatigue:
            raise InputError(f"{joint} is not a fatigue joint of the task; fatigue joints: {', '.join(self.fatigue)}")
        return self.model.params(joint, self.fatigue[joint], {"L_D": self.L_D, "L_R": self.L_R})

    def __post_init__(self) -> None:
        self.validate()  # wherever a Task is made (constructor, replace, from_dict, from_params): every field checked

    def validate(self) -> None:
        """Raise InputError with one line naming the bad field and the valid range (called on every Task made)."""
        for name, value in (("box mass", self.box_mass_kg), ("wrist z", self.wrist_z_m), ("wrist y", self.wrist_y_m)):
            if not is_finite_number(value):
                raise InputError(f"{name} must be a finite number, got {value!r}")
        if not 0 <= self.box_mass_kg <= MAX_MASS_KG:
            raise InputError(f"box mass must be in [0, {MAX_MASS_KG:g}] kg, got {self.box_mass_kg}")
        for name, value in (("wrist z", self.wrist_z_m), ("wrist y", self.wrist_y_m)):
            if problem := range_problem(name, value, *WRIST_RANGE_M, "m (from the ankle; nobody reaches farther)"):
                raise InputError(problem)
        self._validate_lower_body()
        state = self.initial_state
        if not (isinstance(state, (list, tuple)) and len(state) == 3 and all(is_finite_number(v) for v in state)) or (
                min(state) < 0 or max(state) > 1 or abs(sum(state) - 1) > 1e-9):
            raise InputError(f"initial state (M_R, M_A, M_F) must be three numbers in [0, 1] that sum to 1, got {state!r}")
        self._validate_fatigue()
        size = self.box_size_m
        if not (isinstance(size, (list, tuple)) and len(size) == 2 and all(is_finite_number(v) and v >= 0 for v in size)):
            raise InputError(f"box size must be (depth, height) in m, two finite numbers >= 0, got {size!r}")

    def _validate_lower_body(self) -> None:
        """Eq. 36–38's reference angles and half range, the support segment and Eq. 39's ε: finite, ordered, in range."""
        h = self.lower_body_half_range
        if not (is_finite_number(h) and 0 <= h <= math.pi):
            raise InputError(f"lower_body_half_range must be a finite angle in [0, π] rad, got {h!r}")
        ref = self.lower_body_reference
        bad = [j for j, v in (ref.items() if isinstance(ref, Mapping) else []) if not (is_finite_number(v) and abs(v) <= math.pi)]
        if not isinstance(ref, Mapping) or bad:
            raise InputError(f"lower_body_reference must map joints to finite angles in [-π, π] rad, got {ref!r}")
        sup = self.support
        if not (isinstance(sup, (list, tuple)) and len(sup) == 2 and all(is_finite_number(v) for v in sup) and sup[0] < sup[1]):
            raise InputError(f"support must be (heel z, toe z) in m, two finite numbers with heel z < toe z, got {sup!r}")
        eps = self.coupled_failure_tolerance
        if not (is_finite_number(eps) and 0 <= eps < 1):
            raise InputError(f"coupled_failure_tolerance (ε of Eq. 39) must be a finite number in [0, 1), got {eps!r}")

    def _validate_fatigue(self) -> None:
        """The fatigue joints and their rates (finite, > 0, 1/s), and the 3CC factors L_D, L_R."""
        if not isinstance(self.fatigue, Mapping) or not self.fatigue:
            raise InputError(f"fatigue must map at least one joint to its parameters, got {self.fatigue!r}")
        if not (is_finite_number(self.L_D) and is_finite_number(self.L_R) and self.L_D > 0 and self.L_R > 0):
            raise InputError(f"L_D and L_R must be finite rates > 0 1/s, got {self.L_D!r}, {self.L_R!r}")
        model = self.model
        for name, values in self.fatigue.items():
            missing = [k for k in model.joint_parameters if k not in values]
            if missing:
                raise InputError(f"fatigue parameters of {name}: the {model.name} model needs {', '.join(missing)}")
            for k in model.joint_parameters:
                v = values[k]
                top, unit = (MAX_REST_MULTIPLIER, "") if k == "r" else (MAX_FATIGUE_RATE_PER_S, " 1/s")
                if not (is_finite_number(v) and 0 < v <= top):
                    raise InputError(f"fatigue parameter {k} of {name} must be a finite number in (0, {top:g}]{unit}, got {shown(v)}")

    def with_fatigue(self, family: str | None = None, rule: str | None = None, r=None, preset: str | None = None) -> Task:
        """This task with the fatigue options a user gave (None: not given; ``r``, ``rule`` or ``preset`` without
        ``family`` mean ``"3cc-r"``); unchanged when none is. See :meth:`with_fatigue_model`."""
        if family is None and (r is not None or rule is not None or preset is not None):
            family = "3cc-r"
        return self if family is None else self.with_fatigue_model(family, rule, r, preset)

    def with_fatigue_model(self, family: str = "3cc-r", rule: str | None = None, r=None, preset: str | None = None) -> Task:
        """This task with the fatigue model ``family`` (``"3cc"``, which drops ``r``, or ``"3cc-r"``) and its parameters.

        ``rule``: the 3CC-r rule (``"rest"`` default, ``"threshold"``, ``"relaxing"``); ``r``: the rest multiplier, one number for every
        joint or joint → number (default: the preset's, else :data:`~fatigue_posture.fatigue.models.DEFAULT_R` = 15); ``preset``: a named
        parameter set (:mod:`fatigue_posture.fatigue.presets`) whose ``F``, ``R`` replace the task's for every joint it covers and whose
        ``r`` is the default (an experiment file's per-joint values win over its ``[fatigue] preset``, :mod:`fatigue_posture.studies.spec`;
        a preset given here overrides the whole task).
        """
        from .fatigue.models import DEFAULT_R, model_name
        from .fatigue.presets import get_preset

        name = model_name(family, rule)
        pre = get_preset(preset) if preset is not None else None
        if pre is not None and family != pre.model:
            raise InputError(f"fatigue preset {pre.name!r} is for the {pre.model} model, not {family}")
        if r is not None and family == "3cc":
            raise InputError("a rest multiplier r needs the 3cc-r fatigue model")
        per_joint = dict(r) if isinstance(r, Mapping) else {}
        unknown = [j for j in per_joint if j not in self.fatigue]
        if unknown:
            raise InputError(f"r given for {', '.join(unknown)}, not fatigue joints; fatigue joints: {', '.join(self.fatigue)}")
        fatigue = {}
        for j, values in self.fatigue.items():
            v = {"F": values["F"], "R": values["R"]}
            if family == "3cc-r":
                if pre is not None:
                    v.update(pre.joint_values(j, v)[0])
                else:
                    v["r"] = values.get("r", DEFAULT_R)
                rj = per_joint.get(j, v["r"] if r is None or isinstance(r, Mapping) else r)
                v["r"] = float(rj) if isinstance(rj, (int, float)) and not isinstance(rj, bool) else rj
            fatigue[j] = v
        return replace(self, fatigue=fatigue, fatigue_model=name)  # checked as it is made

    def nlp_values(self, joints: Sequence[str]) -> dict:
        """The task's values of the NLP parameter blocks (see :mod:`fatigue_posture.optimize.nlp`)."""
        missing = [j for j in joints if j not in self.fatigue]
        if missing:
            raise InputError(f"task has no fatigue parameters for {', '.join(missing)}")
        values = {"box_mass_kg": self.box_mass_kg, "wrist": (self.wrist_z_m, self.wrist_y_m), "box_size": tuple(self.box_size_m),
                  "L_D": self.L_D, "L_R": self.L_R, "initial_state": tuple(self.initial_state)}
        return values | {k: [self.fatigue[j][k] for j in joints] for k in self.model.joint_parameters}

    def is_paper_case(self, params: PaperParameters) -> bool:
        """True when this is exactly the paper's task (Section 5) for ``params``."""
        return self == Task.from_params(params)


def co_failing(times: dict) -> list:
    """The joints failing within :data:`CO_FAILING_REL` of the first, first first ([]: none fails)."""
    first = min(times.values(), default=math.inf)
    return sorted((j for j, t in times.items() if t <= first * (1 + CO_FAILING_REL)), key=times.__getitem__) if math.isfinite(first) else []


def resimulate(task: Task, joint: str, TL: float):
    """Exact solution of one joint of ``task`` under the constant load ``TL``. Eq. 14 gives TL ≥ 0; an unloaded joint (TL = 0, outside the
    simulator's (0, 1]) is simulated at TL = 1e-12, which it holds forever; TL > 1 is clipped to 1 (it fails at once either way)."""
    return task.model.simulate_constant_load(min(max(TL, _TL_MIN), 1.0), task.joint_params(joint), tuple(task.initial_state))


@dataclass
class PostureCheck:
    """The exact re-check of a held posture (SI units).

    Attributes:
        statics: the :class:`~fatigue_posture.body.statics.StaticsResult` of the posture.
        target_load: fatigue joint → TL (Eq. 14).
        joint_endurance_s: fatigue joint → exact endurance (``inf`` if held forever), s.
        failure_condition: fatigue joint → RC(T) − TL at ``T`` (exact), when ``T`` was given.
        endurance_s: min over the fatigue joints, s.
        failing_joint: the first to fail ("" when every joint holds forever).
        failing_joints: every joint within :data:`CO_FAILING_REL` of the first, first first.
        clearance_m: body capsule → exact clearance from the box centred at the posture's wrist, m (negative: the
            box is inside the body there).
    """

    statics: object
    target_load: dict[str, float]
    joint_endurance_s: dict[str, float]
    failure_condition: dict[str, float] = field(default_factory=dict)
    endurance_s: float = math.inf
    failing_joint: str = ""
    failing_joints: list[str] = field(default_factory=list)
    clearance_m: dict[str, float] = field(default_factory=dict)

    @property
    def min_clearance_m(self) -> float:
        """Smallest clearance of any body capsule from the box, m (inf without capsules)."""
        return min(self.clearance_m.values(), default=math.inf)

    @property
    def clears_box(self) -> bool:
        """True when no body capsule enters the box by more than :data:`CLEARANCE_TOL_M`."""
        return self.min_clearance_m >= -CLEARANCE_TOL_M

    def clearance_message(self) -> str:
        """One phrase naming the body part the box overlaps and by how much ("" when clear)."""
        if self.clears_box:
            return ""
        part = min(self.clearance_m, key=self.clearance_m.__getitem__)
        return f"the box overlaps the {part} by {-self.clearance_m[part] * 1000:.1f} mm (box–body clearance)"


def recheck_posture(model, statics, task: Task, q, box_mass_kg: float | None = None, joints: Sequence[str] | None = None,
                    T: float | None = None, clearance: bool = True) -> PostureCheck:
    """Re-evaluate posture ``q`` for ``task``: statics, Eq. 14, exact simulation of every fatigue joint, box clearance. ``model``,
    ``statics``: the :class:`~fatigue_posture.body.model.HumanModel` and its statics; ``q``: configuration in the project order (m, rad);
    ``box_mass_kg`` (kg), ``joints``: the fatigue joints (default: the task's); ``T``: s, when given (and finite) the failure conditions RC(T)
    − TL are sampled there; ``clearance``: also the exact body–box clearance (False: ``clearance_m`` empty)."""
    st = statics.evaluate(q, task.box_mass_kg if box_mass_kg is None else float(box_mass_kg))
    lo, hi = model.torque_limits()
    from .fatigue.three_compartment import target_load

    tl: dict[str, float] = {}
    jt: dict[str, float] = {}
    fc: dict[str, float] = {}
    for j in joints or task.fatigue_joints:
        k = model.index(j)
        tl[j] = float(target_load(st.torques[j], lo[k], hi[k]))
        sim = resimulate(task, j, tl[j])
        jt[j] = sim.endurance_s
        if T is not None and math.isfinite(T):
            fc[j] = float(sim.sample([T], continue_past_failure=True).RC[0] - tl[j])
    first = min(jt.values())
    failing = min(jt, key=jt.__getitem__) if math.isfinite(first) else ""
    co = co_failing(jt)
    wrist = st.frames[model.wrist_frame]
    capsules = statics.box_clearance(q, (wrist["z"], wrist["y"]), task.box_size_m) if clearance else {}
    return PostureCheck(statics=st, target_load=tl, joint_endurance_s=jt, failure_condition=fc, endurance_s=first, failing_joint=failing,
                        failing_joints=co, clearance_m=capsules)
