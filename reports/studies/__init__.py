"""The studies of the paper's "Experiments and Results": grid -> cells -> tables, figures, verdicts.

One module per study. Each study has ``plan(grid, ctx) -> Plan`` (the trainings and evaluations
its grid asks for) and ``analyze(grid, ctx, results, plan) -> Section``; calibration and
qualitative also ``run(grid, ctx)`` their own work after the cells. Trainings are keyed by their
resolved config, so the AV_S run trained on (merge, aggressive) for the adaptation matrix is the
one the coordination, safety and comparison studies evaluate as well ("ours"). What they share:
``reports.studies.common``.
"""

from __future__ import annotations

from typing import Any, Callable

from .adaptation import Adaptation
from .calibration import Calibration
from .comparison import Comparison
from .coordination import Coordination
from .qualitative import Qualitative
from .safety import Safety
from .sensitivity import Sensitivity
from .transfer import Transfer

STUDY_CLASSES: dict[str, Callable[[], Any]] = {
    "calibration": Calibration,
    "adaptation": Adaptation,
    "sensitivity": Sensitivity,
    "coordination": Coordination,
    "transfer": Transfer,
    "safety": Safety,
    "comparison": Comparison,
    "qualitative": Qualitative,
}
