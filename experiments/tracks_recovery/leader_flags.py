"""The leader-speed flags of the interval experiments (``interval_coverage.py``,
``recovery_intervals.py``), declared once: they set ``FitConfig.leader_speed_filter`` and
``FitConfig.leader_speed_window``, whose meaning is the fit's, not the script's."""

from __future__ import annotations


def add_leader_speed_arguments(
    parser,
    window: float,
    window_help: str,
    filter_help: str = "the leader's speed as recorded, or re-derived in the fit (FitConfig.leader_speed_filter)",
) -> None:
    """``--leader-speed-filter`` (default recorded) and ``--leader-speed-window`` (default ``window`` s)."""
    from socialdrive.calibration.idm_fit import LEADER_SPEED_FILTERS

    parser.add_argument("--leader-speed-filter", choices=LEADER_SPEED_FILTERS, default="recorded", help=filter_help)
    parser.add_argument("--leader-speed-window", type=float, default=window, metavar="S", help=window_help)
