"""fatigue-posture: optimal box-carrying posture and endurance time.

Public API (see the README for the workflow):

* parameters: :func:`load_parameters` (the paper's tables, frozen dataclasses);
* model: :func:`load_model` (a URDF as a Pinocchio model with named joints);
* statics: :func:`build_statics` (named CasADi functions of a held posture);
* the paper's own equations: :mod:`fatigue_posture.dh`.
"""

from .model import HumanModel, load_model
from .params import PaperParameters, load_parameters
from .statics import Statics, StaticsResult, build_statics

__all__ = [
    "HumanModel",
    "PaperParameters",
    "Statics",
    "StaticsResult",
    "build_statics",
    "load_model",
    "load_parameters",
]
__version__ = "0.1.0"
