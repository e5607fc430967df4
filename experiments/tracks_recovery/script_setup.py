"""What the scripts of this folder need before numpy or socialdrive loads, set in one place:

- one BLAS / OpenMP thread per process (``setdefault``: a caller's own setting wins), so that the
  timings are on one core and the fits that run side by side do not oversubscribe the machine;
- this checkout's root first on ``sys.path``, so that a script runs the socialdrive of the
  checkout it sits in, from any working directory.

A script imports it first (this folder is ``sys.path[0]`` when one runs as a script), then numpy:
``from script_setup import HERE`` followed by ``# isort: split``, which keeps the import sorter from
moving numpy above it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
#: this folder, and the repository root two levels above it
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT))
