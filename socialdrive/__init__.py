"""socialdrive: mixed-autonomy traffic research in one import namespace.

The functions a researcher calls from a script are exported here (``socialdrive.api``; see
docs/api.md)::

    import socialdrive as sd
    sd.simulate("merge", "aggressive", episodes=20)        # C, MF, DT of scripted AVs
    sd.classify_driver({"time_headway": 0.5}, "merge")      # a driver's class
    sd.reference_network("comparison", "ours aggressive").evaluate()

The toolkit's packages are ``socialdrive.traffic``, ``socialdrive.centrality``,
``socialdrive.calibration``, ``socialdrive.marl`` and ``socialdrive.reports`` (DESIGN.md). Their
source folders sit at the top of the repository and the build maps them into this namespace
(``package-dir`` in pyproject.toml), so an installed socialdrive adds no other top-level name.
Importing it registers the scenarios with gymnasium, as ``import highway_env`` does for its own;
the exports and the heavier packages (torch for ``marl``) load on first use.
"""

from importlib import import_module as _import_module

from . import traffic as _traffic  # noqa: F401  registers socialdrive/merge-v0, exit-v0, highway-v0

__version__ = "0.1.0"
_PACKAGES = ("traffic", "centrality", "calibration", "marl", "reports")

#: the functions ``socialdrive.api`` defines (its ``__all__`` lists them, then what it re-exports)
_API_FUNCTIONS = (
    "simulate",
    "run_episodes",
    "summarize",
    "make_env",
    "make_simulator",
    "load_presets",
    "classify_driver",
    "calibrate",
    "train",
    "evaluate",
    "run_ablation",
)

#: exported name -> the module that defines it (imported on first use: ``import socialdrive``
#: stays light, no torch)
_EXPORTS = {
    **{name: "socialdrive.api" for name in _API_FUNCTIONS},
    **{name: "socialdrive.traffic.defaults" for name in ("DEFAULT_BACKEND", "DEFAULT_LAYOUT", "RUN_SEED", "EVAL_SEED")},
    **{name: "socialdrive.reference" for name in ("reference_networks", "reference_network", "ReferenceNetwork")},
    "DriverParams": "socialdrive.traffic.params",
    "ScenarioOptions": "socialdrive.traffic.options",
    "SCENARIOS": "socialdrive.traffic.scenarios",
    "BEHAVIORS": "socialdrive.traffic.scenarios",
    "ENV_IDS": "socialdrive.traffic.registration",
}

__all__ = sorted(_EXPORTS) + list(_PACKAGES)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(_import_module(_EXPORTS[name]), name)
        globals()[name] = value  # found once: later look-ups skip this function
        return value
    if name in _PACKAGES:  # a subpackage not imported yet: import it on first use
        return _import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'socialdrive' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
