"""Every docstring example in the package runs and gives what it says.

The modules are imported by their installed names (``socialdrive.traffic.tracks``), not collected
from the source folders: pytest's ``--doctest-modules`` would import ``traffic/tracks.py`` as a
top-level ``traffic`` and load a second copy of the package beside ``socialdrive.traffic``.
An example that needs a display or the network is marked ``# doctest: +SKIP``.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import socialdrive

OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _modules() -> list[str]:
    names = []
    for pkg in socialdrive._PACKAGES:
        sub = importlib.import_module(f"socialdrive.{pkg}")
        names.append(sub.__name__)
        names += [m.name for m in pkgutil.walk_packages(sub.__path__, prefix=f"{sub.__name__}.")]
    names += [
        m.name
        for m in pkgutil.walk_packages(socialdrive.__path__, prefix="socialdrive.")
        if m.name.split(".")[1] not in socialdrive._PACKAGES
    ]
    return sorted(set(names))


def _with_examples() -> list[str]:
    finder = doctest.DocTestFinder(exclude_empty=True)
    out = []
    for name in _modules():
        if name.endswith("__main__"):
            continue
        try:
            module = importlib.import_module(name)
        except ImportError:  # an optional extra (numba, ray) that is not installed
            continue
        if any(t.examples for t in finder.find(module)):
            out.append(name)
    return out


MODULES = _with_examples()


def test_the_examples_are_found():
    # the tracks and centrality modules carry worked examples; finding none means the walk broke
    assert "socialdrive.traffic.tracks" in MODULES and len(MODULES) >= 10


@pytest.mark.parametrize("module", MODULES)
def test_docstring_examples(module):
    result = doctest.testmod(importlib.import_module(module), optionflags=OPTIONS, report=False)
    assert result.attempted > 0
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {module} fail (python -m doctest -v)"


def test_no_top_level_copy_of_a_package_is_loaded():
    # Every module above was imported by its socialdrive name; a stray `import traffic` anywhere
    # would have loaded the source folder a second time as a top-level package.
    stray = sorted(m for m in __import__("sys").modules if m.split(".")[0] in socialdrive._PACKAGES)
    assert stray == []
