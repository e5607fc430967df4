"""The anchor rows of a calibration sweep: the paper's Table 3 presets and the anchors of the
classifier's two axes, simulated under the sweep's protocol beside its samples.

A module of its own so that the sweep (which adds these rows) and the fit (which reads them)
do not import each other.
"""

from __future__ import annotations

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.params import LATERAL_FIELDS, LONGITUDINAL_FIELDS, DriverParams

ANCHOR_IDS = {"aggressive": -1, "moderate": -2, "conservative": -3}
#: role -> class -> sample id of every anchor row (the paper presets and the two axes' anchors)
ANCHOR_ROLES = {
    "anchor": ANCHOR_IDS,
    "anchor_lateral": {"aggressive": -4, "moderate": -5, "conservative": -6},
    "anchor_longitudinal": {"aggressive": -7, "moderate": -8, "conservative": -9},
}


def axis_anchors() -> dict[str, dict[str, DriverParams]]:
    """Role -> class -> anchor preset: ``anchor`` the paper's Table 3; ``anchor_lateral`` the
    moderate preset with the class's MOBIL fields (``traffic.params.LATERAL_FIELDS``);
    ``anchor_longitudinal`` with its IDM fields (``LONGITUDINAL_FIELDS``)."""
    paper = _presets.paper()
    base = paper["moderate"]
    out = {"anchor": paper}
    for role, names in (("anchor_lateral", LATERAL_FIELDS), ("anchor_longitudinal", LONGITUDINAL_FIELDS)):
        out[role] = {c: base.replace(**{f: getattr(paper[c], f) for f in names}) for c in paper}
    return out
