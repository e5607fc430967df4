"""Graph centrality of traffic and the style likelihood estimates (SLE) of drivers.

The behaviour classifier of the paper (section "Modeling Driver Behaviors", after the CMetric
measure of Chandra et al. 2020). A leaf package: numpy and scipy on plain arrays, pandas only
for the table of :func:`style_estimates`. Positions are ``(T, N, 2)`` in metres with NaN where
a vehicle is absent, speeds ``(T, N)`` in m/s, ``dt`` in seconds, ``radius`` in metres.

- :func:`traffic_graph` -- weighted adjacency A_t of every frame, ``(T, N, N)``
- :func:`closeness_centrality` -- C_C, ``(T, N)``, equal to networkx per frame
- :func:`degree_centrality` -- C_D, the running count of new not-faster neighbours, ``(T, N)``
- :func:`sle` -- ``|d series / dt|``, optionally Savitzky-Golay smoothed
- :func:`style_estimates` -- SLE_l / SLE_o maximum and mean per vehicle, a DataFrame

Lateral style (``centrality.lateral``; lanes ``(T, N)`` as well):

- :func:`lane_changes`, :func:`lane_change_rate` -- signed lane changes and changes per minute
- :func:`cut_ins` -- per lane change: side, gaps accepted (m, s), braking imposed on the new follower
- :func:`cut_in_degree` -- running count of vehicles put within a time gap behind by own lane changes
- :func:`lane_closeness_centrality` -- closeness on the lane-aware distance sqrt(dx^2 + (c dlane)^2)
- :func:`lateral_estimates` -- their per-vehicle rates and the mean SLE of lane-aware closeness
"""

from .closeness import closeness_centrality
from .degree import degree_centrality
from .graph import traffic_graph
from .lateral import (
    cut_in_degree,
    cut_ins,
    lane_change_rate,
    lane_changes,
    lane_closeness_centrality,
    lateral_estimates,
)
from .sle import sle, style_estimates

__all__ = [
    "traffic_graph",
    "closeness_centrality",
    "degree_centrality",
    "sle",
    "style_estimates",
    "lane_changes",
    "lane_change_rate",
    "cut_ins",
    "cut_in_degree",
    "lane_closeness_centrality",
    "lateral_estimates",
]
