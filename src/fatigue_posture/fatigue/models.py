"""The fatigue-model interface and its registry.

A :class:`FatigueModel` says which parameters a joint needs
(:attr:`~FatigueModel.joint_parameters`, e.g. ``F`` and ``R``) and which are
shared by every joint (:attr:`~FatigueModel.shared_parameters`, ``L_D`` and
``L_R``), and gives the maths the rest of the package uses:

* :meth:`~FatigueModel.failure_margin` — the exact ``RC(T) − TL`` under a
  constant load (the optimizer's constraint; numbers or CasADi);
* :meth:`~FatigueModel.endurance_limit` — the target load below which a
  constant load is held forever;
* :meth:`~FatigueModel.simulate_constant_load` — the exact simulator;
* :meth:`~FatigueModel.simulate_time_varying` — the independent ``solve_ivp``
  simulator for ``TL(t)``.

The optimizer, the task, the studies and the command line look a model up by
name in :data:`FATIGUE_MODELS` (:func:`get_fatigue_model`); adding a model is
a subclass and one registry entry.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import MappingProxyType, SimpleNamespace
from typing import ClassVar, Mapping

from ..errors import InputError
from .backend import is_casadi
from .three_compartment import ThreeCompartmentParams, failure_margin, infinite_endurance_threshold

__all__ = ["FatigueModel", "ThreeCompartmentModel", "FATIGUE_MODELS", "get_fatigue_model", "DEFAULT_FATIGUE_MODEL"]


class FatigueModel(ABC):
    """A compartment fatigue model of one joint under a target load TL (fraction of strength).

    Attributes:
        name: registry key (``"3cc"``).
        title: one line for messages and plots.
        joint_parameters: per-joint parameter names (rates in 1/s unless said).
        shared_parameters: parameter names shared by every joint.
        state_names: the compartments, in state order.
    """

    name: ClassVar[str]
    title: ClassVar[str]
    joint_parameters: ClassVar[tuple[str, ...]]
    shared_parameters: ClassVar[tuple[str, ...]]
    state_names: ClassVar[tuple[str, ...]] = ("MR", "MA", "MF")

    def params(self, joint: str, values: Mapping, shared: Mapping):
        """The parameter object of one joint: numeric values give a checked record, symbols a namespace."""
        merged = {**{k: shared[k] for k in self.shared_parameters}, **{k: values[k] for k in self.joint_parameters}}
        if any(is_casadi(v) for v in merged.values()):
            return SimpleNamespace(joint=joint, **merged)
        return self.numeric_params(joint, {k: float(v) for k, v in merged.items()})

    @abstractmethod
    def numeric_params(self, joint: str, values: Mapping[str, float]):
        """A validated numeric parameter record of one joint."""

    @abstractmethod
    def failure_margin(self, T, TL, p, initial):
        """Exact ``RC(T) − TL`` for a constant ``TL`` from ``initial`` (numbers, arrays or CasADi)."""

    @abstractmethod
    def endurance_limit(self, p):
        """Target load below which a constant load is held forever (numbers or CasADi)."""

    @abstractmethod
    def simulate_constant_load(self, TL: float, p, initial):
        """Exact solution for a constant target load (a ``ConstantLoadResult``)."""

    @abstractmethod
    def simulate_time_varying(self, target_load_fn, p, initial, *, t_end: float, **kwargs):
        """Independent ``solve_ivp`` solution for ``TL(t)`` (a ``TimeVaryingResult``)."""


class ThreeCompartmentModel(FatigueModel):
    """The paper's three-compartment controller model (Eq. 8–14; Xia & Frey-Law 2008)."""

    name = "3cc"
    title = "three-compartment controller (3CC), Eq. 8–14"
    joint_parameters = ("F", "R")
    shared_parameters = ("L_D", "L_R")

    def numeric_params(self, joint, values):
        return ThreeCompartmentParams(joint=joint, **values)

    def failure_margin(self, T, TL, p, initial):
        return failure_margin(T, TL, p, initial)

    def endurance_limit(self, p):
        return infinite_endurance_threshold(p)

    def simulate_constant_load(self, TL, p, initial):
        from .exact import simulate_constant_load

        return simulate_constant_load(TL, p, initial)

    def simulate_time_varying(self, target_load_fn, p, initial, *, t_end, **kwargs):
        from .ode import simulate_time_varying

        return simulate_time_varying(target_load_fn, p, initial, t_end=t_end, **kwargs)


#: name → model; the ``[fatigue] model`` key of experiment files and ``--fatigue-model`` choose from it.
FATIGUE_MODELS: Mapping[str, FatigueModel] = MappingProxyType({"3cc": ThreeCompartmentModel()})
DEFAULT_FATIGUE_MODEL = "3cc"


def get_fatigue_model(name: str) -> FatigueModel:
    """The registered model called ``name``; InputError listing the valid names otherwise."""
    try:
        return FATIGUE_MODELS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown fatigue model {name!r}; valid: {', '.join(FATIGUE_MODELS)}") from None
