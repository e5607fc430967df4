"""The driver equations (IDM and MOBIL), vectorised over numpy arrays.

This is the one definition every backend uses: the highway-env vehicles of the reference backend
call these functions, and so does the batched fast backend.
"""

from __future__ import annotations

import numpy as np

from .params import DriverParamArrays, DriverParams

Params = DriverParams | DriverParamArrays


def desired_gap(params: Params, speed, approach_rate):
    """IDM desired gap d* [m].

    d* = d0 + max(0, v T0 + v dv / (2 sqrt(a_max a_des)))

    The dynamic part is clipped at 0 as in Treiber et al. (2000): a leader pulling away quickly
    must not make d* negative (its square would then read as a reason to brake).

    >>> from socialdrive.traffic import DriverParams
    >>> float(desired_gap(DriverParams(), speed=20.0, approach_rate=0.0))
    22.0
    """
    speed = np.maximum(np.asarray(speed, dtype=float), 0.0)
    dynamic = speed * params.time_headway + speed * np.asarray(approach_rate, dtype=float) / (
        2.0 * np.sqrt(params.max_accel * params.comfort_decel)
    )
    return params.min_gap + np.maximum(dynamic, 0.0)


def idm_acceleration(params: Params, speed, gap, approach_rate):
    """IDM acceleration [m/s^2].

    dv/dt = a_max [1 - (v / v0)^delta - (d* / d)^2]

    ``gap`` is the bumper-to-bumper distance d to the leader [m] (``inf`` on a free road);
    ``approach_rate`` is dv = v - v_leader [m/s]. A gap at or below zero (overlap) gives a
    very strong deceleration; backends clip the command to what a vehicle can do.

    >>> from socialdrive.traffic import DriverParams
    >>> p = DriverParams()
    >>> float(idm_acceleration(p, speed=0.0, gap=np.inf, approach_rate=0.0)) == p.max_accel
    True
    """
    speed = np.asarray(speed, dtype=float)
    gap = np.asarray(gap, dtype=float)
    free = 1.0 - np.power(np.maximum(speed, 0.0) / params.desired_speed, params.accel_exponent)
    # d*/inf is 0, so a free road needs no special case. np.square (not ** 2) rounds scalars and
    # arrays alike, which keeps the scalar highway backend and the batched fast one bit-identical.
    interaction = np.square(desired_gap(params, speed, approach_rate) / np.maximum(gap, 1e-3))
    return params.max_accel * (free - interaction)


def equilibrium_gap(params: Params, speed):
    """Gap at which IDM acceleration is zero behind a leader of the same speed [m].

    d_eq = (d0 + v T0) / sqrt(1 - (v / v0)^delta)
    """
    speed = np.asarray(speed, dtype=float)
    return (params.min_gap + speed * params.time_headway) / np.sqrt(
        1.0 - np.power(speed / params.desired_speed, params.accel_exponent)
    )


def mobil_incentive(
    params: Params, a_ego, a_ego_new, a_new_follower, a_new_follower_new, a_old_follower, a_old_follower_new
):
    """MOBIL total acceleration gain [m/s^2]:
    a'_ego - a_ego + p ((a'_n - a_n) + (a'_o - a_o)).  A missing follower contributes 0 to both."""
    return (
        np.asarray(a_ego_new)
        - a_ego
        + params.politeness
        * ((np.asarray(a_new_follower_new) - a_new_follower) + (np.asarray(a_old_follower_new) - a_old_follower))
    )


def mobil_accepts(
    params: Params, a_ego, a_ego_new, a_new_follower, a_new_follower_new, a_old_follower, a_old_follower_new
):
    """MOBIL lane-change decision (booleans, vectorised).

    Safety:    a'_n > -b_safe   (the new follower is not made to brake harder than b_safe)
    Incentive: a'_ego - a_ego + p ((a'_n - a_n) + (a'_o - a_o)) > Delta a_th

    Arguments are accelerations [m/s^2]: ``a_x`` now, ``a_x_new`` after the ego's change;
    ``n`` is the follower in the target lane, ``o`` the follower in the current lane.

    >>> from socialdrive.traffic import DriverParams
    >>> bool(mobil_accepts(DriverParams(), 0.0, 1.0, 0.0, 0.0, 0.0, 0.0))
    True
    """
    safe = np.asarray(a_new_follower_new) > -params.safe_braking
    gain = mobil_incentive(
        params, a_ego, a_ego_new, a_new_follower, a_new_follower_new, a_old_follower, a_old_follower_new
    )
    return safe & (gain > params.lane_change_threshold)
