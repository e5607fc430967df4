"""The scenario options' values: validation and the rules they name (``ScenarioOptions`` and
``RoadLayout`` check their fields with these; each message names the option and what it accepts).
"""

from __future__ import annotations

import numpy as np

from .checks import as_float


def check_av_target_speeds(speeds) -> tuple[float, ...]:
    """The scenario option ``av_target_speeds``: at least two increasing, evenly spaced speeds in
    [0, 40] m/s (evenly spaced: the FASTER / SLOWER index is found by linear rounding, as
    highway-env's ``MDPVehicle.speed_to_index``).

    >>> check_av_target_speeds([0, 10, 20, 30])
    (0.0, 10.0, 20.0, 30.0)
    """
    if isinstance(speeds, str):
        raise ValueError(
            f"av_target_speeds={speeds!r} must be a list of speeds in m/s, e.g. (0, 5, 10, 15, 20, 25, 30)"
        )
    try:
        v = np.asarray([float(x) for x in speeds], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"av_target_speeds={speeds!r} must be a list of speeds in m/s, e.g. 0,5,10,15,20,25,30"
        ) from None
    if v.size < 2 or not np.all(np.isfinite(v)) or v[0] < 0 or v[-1] > 40 or not np.all(np.diff(v) > 0):
        raise ValueError(
            f"av_target_speeds={tuple(v.tolist())!r} must hold at least two increasing speeds in [0, 40] m/s"
        )
    step = (v[-1] - v[0]) / (v.size - 1)
    if not np.allclose(np.diff(v), step, rtol=0, atol=1e-9):
        raise ValueError(f"av_target_speeds={tuple(v.tolist())!r} must be evenly spaced (e.g. 0,5,10,15,20,25,30)")
    return tuple(float(x) for x in v)


#: Scenario option ``end_on_crash``: which crash ends an episode, besides the mission vehicle's.
#: ``"all_avs"`` (the default): when every AV has crashed or left; ``"av"``: any AV's crash;
#: ``"any"``: any vehicle's crash (the authors' altruist training and all their testing);
#: ``"av_only"``: an AV's crash (or every AV gone) and nothing else, not even the mission
#: vehicle's crash: the authors' egoist (AV_E) training, where a merger hitting the lane end
#: does not end the egoists' episode.
END_ON_CRASH = ("all_avs", "av", "any", "av_only")


def mission_crash_ends(end_on_crash: str) -> bool:
    """Whether the mission vehicle's crash ends the episode under ``end_on_crash``."""
    return end_on_crash != "av_only"


def av_crash_ends(end_on_crash: str) -> bool:
    """Whether any one AV's crash ends the episode under ``end_on_crash``."""
    return end_on_crash in ("av", "av_only")


def check_speed_floor(value) -> float:
    """The scenario option ``speed_floor`` [m/s] in [0, 20]: no moving (not crashed) vehicle drives
    slower. 0 (the default) only forbids driving backwards; 10 is the authors' fork."""
    v = as_float(value)
    if not (np.isfinite(v) and 0.0 <= v <= 20.0):
        raise ValueError(
            f"speed_floor={value!r} must be a speed in [0, 20] m/s (0: no reversing only; 10: the authors')"
        )
    return v


#: Scenario option ``exit_rule``: how the exiting vehicle reaches the off-ramp. ``lane_change``
#: (physical): it changes into the exit lane (aux_start..aux_end) when both safety criteria
#: hold, and success is being on the off-ramp. ``swerve_at_ramp`` (the authors' route rule): in
#: addition, from the ramp's start (aux_end) a vehicle still on its route heads for the ramp from
#: whatever lane it is in, crossing the lanes between without a safety check; that target counts
#: as the mission decision.
EXIT_RULES = ("lane_change", "swerve_at_ramp")


def check_hv_count(value) -> int | str:
    """The scenario option ``n_hvs``: a count >= 0, or a range ``"LO-HI"`` (0 <= LO <= HI; also a
    pair) drawn per episode; a range with LO == HI is that count.

    >>> check_hv_count("8-14"), check_hv_count((12, 12)), check_hv_count("11")
    ('8-14', 12, 11)
    """
    text = f"{value[0]}-{value[1]}" if isinstance(value, (tuple, list)) and len(value) == 2 else value
    if isinstance(text, str) and "-" in text.strip().lstrip("-"):
        try:
            lo, hi = (int(part) for part in text.strip().split("-"))
        except ValueError:
            lo = hi = -1
        if not 0 <= lo <= hi:
            raise ValueError(f"n_hvs={value!r} must be a count >= 0 or a range LO-HI with 0 <= LO <= HI (e.g. 8-14)")
        return lo if lo == hi else f"{lo}-{hi}"
    count = as_float(text, -1.0)
    if isinstance(text, bool) or not (count >= 0 and count == int(count)):
        raise ValueError(f"n_hvs={value!r} must be a count >= 0 or a range LO-HI with 0 <= LO <= HI (e.g. 8-14)")
    return int(count)


def check_unit_interval(name: str, value) -> float:
    """A number in [0, 1] (``driver_spread``)."""
    v = as_float(value)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}={value!r} must be a number in [0, 1] (a relative standard deviation; 0: off)")
    return v


def check_gap_scale(value) -> tuple[float, float]:
    """The scenario option ``gap_scale``: (lo, hi) with 0.5 <= lo <= hi <= 10 (multiples of the
    equilibrium gap; below 0.5 HV-only traffic starts colliding)."""
    try:
        lo, hi = (float(v) for v in (value.split(",") if isinstance(value, str) else value))
    except (TypeError, ValueError):
        lo = hi = float("nan")
    if not 0.5 <= lo <= hi <= 10.0:
        raise ValueError(f"gap_scale={value!r} must be two numbers lo,hi with 0.5 <= lo <= hi <= 10 (e.g. 0.8,1.6)")
    return lo, hi


def check_urgent_merge(distance, braking) -> tuple[float, float]:
    """The scenario options ``urgent_merge_distance`` [m] (>= 0; 0 turns it off) and
    ``urgent_merge_braking`` [m/s^2] (> 0)."""
    try:
        d, b = float(distance), float(braking)
    except (TypeError, ValueError):
        raise ValueError(
            f"urgent_merge_distance={distance!r} and urgent_merge_braking={braking!r} must be numbers"
        ) from None
    if not (np.isfinite(d) and d >= 0):
        raise ValueError(f"urgent_merge_distance={distance!r} must be >= 0 m (0: off)")
    if not (np.isfinite(b) and b > 0):
        raise ValueError(f"urgent_merge_braking={braking!r} must be > 0 m/s^2")
    return d, b
