"""The worked examples in the docstrings of the tracks modules run and give what they say."""
from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize("module", ["traffic.tracks", "calibration.idm_fit", "calibration.tracks",
                                    "calibration.tracks_summary", "calibration.ngsim_export"])
def test_docstring_examples(module):
    result = doctest.testmod(importlib.import_module(module))
    assert result.attempted > 0 and result.failed == 0
