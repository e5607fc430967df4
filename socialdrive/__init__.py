"""socialdrive: mixed-autonomy traffic research in one import namespace.

The toolkit's packages are ``socialdrive.traffic``, ``socialdrive.centrality``,
``socialdrive.calibration``, ``socialdrive.marl`` and ``socialdrive.reports`` (DESIGN.md). Their
source folders sit at the top of the repository and the build maps them into this namespace
(``package-dir`` in pyproject.toml), so an installed socialdrive adds no other top-level name.
Importing it registers the scenarios with gymnasium, as ``import highway_env`` does for its own;
the heavier packages (torch for ``marl``) load on first use.
"""
from importlib import import_module as _import_module

from . import traffic as _traffic  # noqa: F401  registers socialdrive/merge-v0, exit-v0, highway-v0

__version__ = "0.1.0"
_PACKAGES = ("traffic", "centrality", "calibration", "marl", "reports")


def __getattr__(name):
    if name in _PACKAGES:  # a subpackage not imported yet: import it on first use
        return _import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'socialdrive' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_PACKAGES))
