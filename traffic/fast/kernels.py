"""Array kernels of the fast backend: highway-env's vehicle mechanics on arrays of shape (B, N).

Each function is the vectorised form of one highway-env 1.12.1 method on straight lanes (heading
of every lane 0, lane centre ``y_l``), written from its source so that the two backends integrate
the same equations with the same constants:

- ``bicycle_step``: ``Vehicle.step`` (kinematic bicycle model, explicit Euler at the simulation
  frequency) with ``Vehicle.clip_actions`` (crashed vehicles brake with ``a = -v``).
- ``steering_control``: ``ControlledVehicle.steering_control`` (lateral position -> lateral speed
  -> heading -> heading rate -> steering, gains ``KP_LATERAL``, ``KP_HEADING``).
- ``rectangles_collide``: ``utils.are_polygons_intersecting`` (separating axes of two oriented
  rectangles, with the swept "will intersect within dt" test and its translation vector).

No Python loop over vehicles: every function takes arrays of any broadcastable shape.
"""

from __future__ import annotations

import numpy as np

# The controller's constants are the kernels' public names too (K.TAU_ACC ...).
from ..controller import (
    KP_A,
    KP_HEADING,
    KP_LATERAL,
    MAX_SPEED,
    MAX_STEERING_ANGLE,
    MIN_SPEED,  # noqa: F401
    VEHICLE_LENGTH,
)


def not_zero(x, eps: float = 1e-2):
    """``utils.not_zero``: x, or +-eps when |x| <= eps (sign of x, +eps for 0)."""
    x = np.asarray(x, dtype=float)
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def wrap_to_pi(x):
    return ((x + np.pi) % (2.0 * np.pi)) - np.pi


def _clip(x, low, high):
    """np.clip without its Python wrapper (same values, also for NaN)."""
    return np.minimum(np.maximum(x, low), high)


def steering_control(y, heading, speed, lane_y):
    """Steering angle [rad] that brings a vehicle onto the centre line ``y = lane_y`` of a straight
    lane of heading 0 (``ControlledVehicle.steering_control``).

    v_lat* = -KP_LATERAL (y - lane_y);  psi* = clip(arcsin(v_lat* / v), -pi/4, pi/4);
    psi_dot* = KP_HEADING wrap(psi* - psi);  beta = arcsin(L/2 psi_dot* / v);  delta = arctan(2 tan beta)
    """
    speed_nz = not_zero(speed)
    lateral_speed_command = -KP_LATERAL * (y - lane_y)
    heading_command = np.arcsin(_clip(lateral_speed_command / speed_nz, -1.0, 1.0))
    heading_ref = _clip(heading_command, -np.pi / 4.0, np.pi / 4.0)
    heading_rate_command = KP_HEADING * wrap_to_pi(heading_ref - heading)
    slip_angle = np.arcsin(_clip(VEHICLE_LENGTH / 2.0 / speed_nz * heading_rate_command, -1.0, 1.0))
    steering = np.arctan(2.0 * np.tan(slip_angle))
    return _clip(steering, -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


def speed_control(speed, target_speed):
    """``ControlledVehicle.speed_control``: a = KP_A (v* - v) [m/s^2]."""
    return KP_A * (target_speed - speed)


def bicycle_step(x, y, heading, speed, steering, acceleration, crashed, dt, speed_floor: float = 0.0, crashing=None):
    """One Euler step of ``Vehicle.step`` (in place on float arrays; returns nothing).

    beta = arctan(tan(delta) / 2);  p += v (cos(psi + beta), sin(psi + beta)) dt;
    psi += v sin(beta) / (L/2) dt;  v += a dt.  A crashed vehicle steers 0 and brakes with a = -v;
    speeds beyond +-MAX_SPEED are pulled back (``clip_actions``). Then v = max(v, floor): no
    vehicle drives backwards (floor 0), and with the option ``speed_floor`` no vehicle that has
    not crashed drives slower than it (``traffic.highway.vehicles.LaneMixin.step``). ``crashing``:
    vehicles whose pending impact crashes them in this step (highway-env sets ``crashed`` before
    the floor is applied, so they get no floor either).
    """
    if crashed.any():
        steering = np.where(crashed, 0.0, steering)
        acceleration = np.where(crashed, -1.0 * speed, acceleration)
    if (np.abs(speed) > MAX_SPEED).any():  # MIN_SPEED = -MAX_SPEED
        acceleration = np.where(
            speed > MAX_SPEED,
            np.minimum(acceleration, MAX_SPEED - speed),
            np.where(speed < MIN_SPEED, np.maximum(acceleration, MIN_SPEED - speed), acceleration),
        )
    beta = np.arctan(0.5 * np.tan(steering))
    x += speed * np.cos(heading + beta) * dt
    y += speed * np.sin(heading + beta) * dt
    heading += speed * np.sin(beta) / (VEHICLE_LENGTH / 2.0) * dt
    speed += acceleration * dt
    if speed_floor > 0.0:
        done = crashed if crashing is None else crashed | crashing
        np.maximum(speed, np.where(done, 0.0, speed_floor), out=speed)
    else:
        np.maximum(speed, 0.0, out=speed)


_SPLIT = 134217729.0  # 2**27 + 1, Veltkamp's splitting constant for float64


def fma(a, b, c):
    """a * b + c rounded once (a fused multiply-add), vectorised, from error-free transformations
    (Dekker's product, Knuth's sum). numpy's 2-vector ``dot`` / ``linalg.norm``, which highway-env
    uses for its rectangle projections, evaluate ``fma(x1, y1, x0 * y0)``; reproducing that
    rounding keeps a collision's impact identical to the last bit on both backends."""
    p = a * b
    ta = _SPLIT * a
    a_hi = ta - (ta - a)
    a_lo = a - a_hi
    tb = _SPLIT * b
    b_hi = tb - (tb - b)
    b_lo = b - b_hi
    e = ((a_hi * b_hi - p) + a_hi * b_lo + a_lo * b_hi) + a_lo * b_lo
    s = p + c
    bb = s - p
    t = (p - (s - bb)) + (c - bb)
    return s + (t + e)


def dot2(x0, x1, y0, y1):
    """numpy's ``dot`` of two 2-vectors, bit for bit: fma(x1, y1, x0 y0)."""
    return fma(x1, y1, x0 * y0)


def _interval_distance(min_a, max_a, min_b, max_b):
    """``utils.interval_distance``: negative when the intervals overlap."""
    return np.where(min_a < min_b, min_b - max_a, min_a - max_b)


def rectangle_corners(x, y, heading, length, width):
    """Corners (..., 4) of oriented rectangles in ``RoadObject.polygon``'s order and arithmetic
    (rotate the corner offsets, then add the centre), so both backends get the same bits."""
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    hl, hw = (np.asarray(length, float) / 2.0)[..., None], (np.asarray(width, float) / 2.0)[..., None]
    px = np.concatenate([-hl, -hl, hl, hl], axis=-1)
    py = np.concatenate([-hw, hw, hw, -hw], axis=-1)
    return c * px + (-s) * py + np.asarray(x)[..., None], s * px + c * py + np.asarray(y)[..., None]


def rectangles_collide(xa, ya, ha, la, wa, vxa, vya, xb, yb, hb, lb, wb, vxb, vyb, dt):
    """``_sat(..., exact=True)`` where it matters: a plain-arithmetic pass first, then the exact
    one for the pairs that (nearly) touch, whose translation is used. See ``_sat``."""
    args = (xa, ya, ha, la, wa, vxa, vya, xb, yb, hb, lb, wb, vxb, vyb, dt)
    inter, will, margin = _sat_centres(*args)
    tx, ty = np.zeros(np.shape(xa)), np.zeros(np.shape(xa))
    redo = inter | will | (margin < 1e-9)
    if redo.any():
        sub = [np.broadcast_to(np.asarray(v, dtype=float), np.shape(xa))[redo] if np.ndim(v) else v for v in args]
        inter[redo], will[redo], tx[redo], ty[redo], _ = _sat(*sub, exact=True)
    return inter, will, tx, ty


def _sat_centres(xa, ya, ha, la, wa, vxa, vya, xb, yb, hb, lb, wb, vxb, vyb, dt):
    """The decisions of ``_sat`` from centres and half extents (a rectangle projects onto a unit
    axis n as c.n +- (L/2 |u.n| + W/2 |v.n|)): few operations, equal to ``_sat`` up to rounding,
    with the smallest |interval distance| so that near-ties can be re-decided exactly."""
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    # The four distinct axes (a's length and width directions, then b's), stacked last.
    nx = np.stack([ca, -sa, cb, -sb], axis=-1)
    ny = np.stack([sa, ca, sb, cb], axis=-1)
    e = lambda v: np.asarray(v, dtype=float)[..., None]  # noqa: E731
    ra = 0.5 * e(la) * np.abs(e(ca) * nx + e(sa) * ny) + 0.5 * e(wa) * np.abs(e(ca) * ny - e(sa) * nx)
    rb = 0.5 * e(lb) * np.abs(e(cb) * nx + e(sb) * ny) + 0.5 * e(wb) * np.abs(e(cb) * ny - e(sb) * nx)
    pa = e(xa - xb) * nx + e(ya - yb) * ny  # centre of a relative to b, projected
    gap = np.abs(pa) - ra - rb  # interval distance now
    vp = e(vxa * dt - vxb * dt) * nx + e(vya * dt - vyb * dt) * ny
    min_a = pa - ra + np.minimum(vp, 0.0)  # a's interval stretched by the displacement
    max_a = pa + ra + np.maximum(vp, 0.0)
    dist = np.where(min_a < -rb, -rb - max_a, min_a - rb)
    inter = ~(gap > 0).any(axis=-1)
    will = ~(dist > 0).any(axis=-1)
    margin = np.minimum(np.abs(gap), np.abs(dist)).min(axis=-1)
    return inter, will, margin


def _sat(xa, ya, ha, la, wa, vxa, vya, xb, yb, hb, lb, wb, vxb, vyb, dt, exact: bool = True):
    """Separating-axis test of pairs of oriented rectangles (``utils.are_polygons_intersecting``).

    Rectangle a has centre (xa, ya), heading ha, length la, width wa and velocity (vxa, vya); the
    same for b (1-D arrays over pairs). Returns ``(intersecting, will_intersect, tx, ty, margin)``:
    overlapping now; overlapping within ``dt`` when a sweeps by its displacement relative to b;
    the translation of smallest magnitude that separates them (pointing from b to a), which
    highway-env applies as the impact; and the smallest |interval distance|. The projections
    are taken from the corners along the normalised edge normals of a then b (8 axes, the first
    of minimal |distance| giving the translation), as highway-env does; with ``exact`` the dot
    products round as numpy's do, so that a translation is the same to the last bit.
    """
    dot = dot2 if exact else (lambda x0, x1, y0, y1: x0 * y0 + x1 * y1)
    ax_, ay_ = rectangle_corners(xa, ya, ha, la, wa)  # (M, 4)
    bx_, by_ = rectangle_corners(xb, yb, hb, lb, wb)
    # Edge normals of a's polygon then b's: (M, 8).
    px, py = np.concatenate([ax_, bx_], axis=-1), np.concatenate([ay_, by_], axis=-1)
    nxt = np.concatenate([np.roll(ax_, -1, axis=-1), np.roll(bx_, -1, axis=-1)], axis=-1)
    nyt = np.concatenate([np.roll(ay_, -1, axis=-1), np.roll(by_, -1, axis=-1)], axis=-1)
    nx = -nyt + py
    ny = nxt - px
    norm = np.sqrt(dot(nx, ny, nx, ny))
    nx, ny = nx / norm, ny / norm
    proj_a = dot(ax_[..., None, :], ay_[..., None, :], nx[..., None], ny[..., None])  # (M, 8, 4)
    proj_b = dot(bx_[..., None, :], by_[..., None, :], nx[..., None], ny[..., None])
    min_a, max_a = proj_a.min(axis=-1), proj_a.max(axis=-1)
    min_b, max_b = proj_b.min(axis=-1), proj_b.max(axis=-1)
    d0 = _interval_distance(min_a, max_a, min_b, max_b)
    dxv = (vxa * dt - vxb * dt)[..., None]
    dyv = (vya * dt - vyb * dt)[..., None]
    vp = dot(nx, ny, dxv, dyv)
    min_a = np.where(vp < 0, min_a + vp, min_a)
    max_a = np.where(vp < 0, max_a, max_a + vp)
    dist = _interval_distance(min_a, max_a, min_b, max_b)
    intersecting = ~(d0 > 0).any(axis=-1)
    will = ~(dist > 0).any(axis=-1)
    k = np.argmin(np.abs(dist), axis=-1)[..., None]  # first axis of minimal |distance|
    best = np.take_along_axis(np.abs(dist), k, axis=-1)[..., 0]
    nxk = np.take_along_axis(nx, k, axis=-1)[..., 0]
    nyk = np.take_along_axis(ny, k, axis=-1)[..., 0]
    # Translation axis pointing from b's centre to a's (centres as corner means).
    cdx = ax_.mean(axis=-1) - bx_.mean(axis=-1)
    cdy = ay_.mean(axis=-1) - by_.mean(axis=-1)
    sign = np.where(dot(cdx, cdy, nxk, nyk) > 0, 1.0, -1.0)
    margin = np.minimum(np.abs(d0), np.abs(dist)).min(axis=-1)
    return intersecting, will, best * sign * nxk, best * sign * nyk, margin
