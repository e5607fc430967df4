"""Simulation layer: driver models, scenarios, backends, trajectories, metrics (a leaf package)."""

from . import drivers, presets, registration
from .options import ScenarioOptions
from .params import DriverParamArrays, DriverParams
from .scenarios import BEHAVIORS, SCENARIOS, RoadLayout, default_layout
from .trajectory import Trajectory

__all__ = [
    "ScenarioOptions",
    "DriverParams",
    "DriverParamArrays",
    "Trajectory",
    "RoadLayout",
    "default_layout",
    "SCENARIOS",
    "BEHAVIORS",
    "drivers",
    "presets",
    "make_env",
    "make_simulator",
]


registration.register()  # gymnasium.make("socialdrive/merge-v0") works after ``import traffic``


def make_env(*args, **kwargs):
    """Single-episode gymnasium env of a scenario; see ``traffic.backends.make_env``."""
    from .backends import make_env as _make_env

    return _make_env(*args, **kwargs)


def make_simulator(*args, **kwargs):
    """Batched simulator of B episodes on either backend; see ``traffic.backends.make_simulator``."""
    from .backends import make_simulator as _make_simulator

    return _make_simulator(*args, **kwargs)
