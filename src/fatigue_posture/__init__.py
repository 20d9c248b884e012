"""fatigue-posture: optimal box-carrying posture and endurance time."""

from .params import PaperParameters, load_parameters

__all__ = ["PaperParameters", "load_parameters"]
__version__ = "0.1.0"
