"""socialdrive: the distribution's name space.

The toolkit itself lives in the packages ``traffic``, ``centrality``, ``calibration``, ``marl``
and ``reports`` (see DESIGN.md). ``socialdrive.traffic`` etc. are reachable as attributes.
Importing it registers the scenarios with gymnasium, as ``import highway_env`` does for its own.
"""
from importlib import import_module as _import_module

import traffic as _traffic  # noqa: F401  registers socialdrive/merge-v0, socialdrive/exit-v0 with gymnasium

__version__ = "0.1.0"
_PACKAGES = ("traffic", "centrality", "calibration", "marl", "reports")


def __getattr__(name):
    if name in _PACKAGES:
        return _import_module(name)
    raise AttributeError(f"module 'socialdrive' has no attribute {name!r}")
