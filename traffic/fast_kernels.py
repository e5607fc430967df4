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

# ControlledVehicle / Vehicle constants (highway_env.vehicle.controller, kinematics).
TAU_ACC = 0.6            # [s]
TAU_HEADING = 0.2        # [s]
TAU_LATERAL = 0.6        # [s]
TAU_PURSUIT = 0.5 * TAU_HEADING
KP_A = 1.0 / TAU_ACC
KP_HEADING = 1.0 / TAU_HEADING
KP_LATERAL = 1.0 / TAU_LATERAL
MAX_STEERING_ANGLE = np.pi / 3.0
MAX_SPEED = 40.0         # [m/s], Vehicle.MAX_SPEED
MIN_SPEED = -40.0
VEHICLE_LENGTH = 5.0     # Vehicle.LENGTH: also the wheelbase of the bicycle model (LENGTH / 2 each side)


def not_zero(x, eps: float = 1e-2):
    """``utils.not_zero``: x, or +-eps when |x| <= eps (sign of x, +eps for 0)."""
    x = np.asarray(x, dtype=float)
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def wrap_to_pi(x):
    return ((x + np.pi) % (2.0 * np.pi)) - np.pi


def steering_control(y, heading, speed, lane_y):
    """Steering angle [rad] that brings a vehicle onto the centre line ``y = lane_y`` of a straight
    lane of heading 0 (``ControlledVehicle.steering_control``).

    v_lat* = -KP_LATERAL (y - lane_y);  psi* = clip(arcsin(v_lat* / v), -pi/4, pi/4);
    psi_dot* = KP_HEADING wrap(psi* - psi);  beta = arcsin(L/2 psi_dot* / v);  delta = arctan(2 tan beta)
    """
    speed_nz = not_zero(speed)
    lateral_speed_command = -KP_LATERAL * (y - lane_y)
    heading_command = np.arcsin(np.clip(lateral_speed_command / speed_nz, -1.0, 1.0))
    heading_ref = np.clip(heading_command, -np.pi / 4.0, np.pi / 4.0)
    heading_rate_command = KP_HEADING * wrap_to_pi(heading_ref - heading)
    slip_angle = np.arcsin(np.clip(VEHICLE_LENGTH / 2.0 / speed_nz * heading_rate_command, -1.0, 1.0))
    steering = np.arctan(2.0 * np.tan(slip_angle))
    return np.clip(steering, -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


def speed_control(speed, target_speed):
    """``ControlledVehicle.speed_control``: a = KP_A (v* - v) [m/s^2]."""
    return KP_A * (target_speed - speed)


def bicycle_step(x, y, heading, speed, steering, acceleration, crashed, dt):
    """One Euler step of ``Vehicle.step`` (in place on float arrays; returns nothing).

    beta = arctan(tan(delta) / 2);  p += v (cos(psi + beta), sin(psi + beta)) dt;
    psi += v sin(beta) / (L/2) dt;  v += a dt.  A crashed vehicle steers 0 and brakes with a = -v;
    speeds beyond +-MAX_SPEED are pulled back (``clip_actions``).
    """
    steering = np.where(crashed, 0.0, steering)
    acceleration = np.where(crashed, -1.0 * speed, acceleration)
    acceleration = np.where(speed > MAX_SPEED, np.minimum(acceleration, MAX_SPEED - speed),
                            np.where(speed < MIN_SPEED, np.maximum(acceleration, MIN_SPEED - speed),
                                     acceleration))
    beta = np.arctan(0.5 * np.tan(steering))
    x += speed * np.cos(heading + beta) * dt
    y += speed * np.sin(heading + beta) * dt
    heading += speed * np.sin(beta) / (VEHICLE_LENGTH / 2.0) * dt
    speed += acceleration * dt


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
    """Separating-axis test of pairs of oriented rectangles (``utils.are_polygons_intersecting``).

    Rectangle a has centre (xa, ya), heading ha, length la, width wa and velocity (vxa, vya); the
    same for b (1-D arrays over pairs). Returns ``(intersecting, will_intersect, tx, ty)``:
    overlapping now; overlapping within ``dt`` when a sweeps by its displacement relative to b;
    and the translation of smallest magnitude that separates them (pointing from b to a),
    which highway-env applies as the impact. The projections are taken from the corners along
    the normalised edge normals of a then b, as highway-env does, so that a translation is the
    same to the last bit on both backends.
    """
    ax_, ay_ = rectangle_corners(xa, ya, ha, la, wa)
    bx_, by_ = rectangle_corners(xb, yb, hb, lb, wb)
    dxv = vxa * dt - vxb * dt
    dyv = vya * dt - vyb * dt
    # Centre difference from the corner means (the sign of the translation only).
    cdx = ax_.mean(axis=-1) - bx_.mean(axis=-1)
    cdy = ay_.mean(axis=-1) - by_.mean(axis=-1)
    shape = np.shape(ax_)[:-1]
    intersecting = np.ones(shape, dtype=bool)
    will = np.ones(shape, dtype=bool)
    best = np.full(shape, np.inf)
    tx = np.zeros(shape)
    ty = np.zeros(shape)
    for px, py in ((ax_, ay_), (bx_, by_)):
        for k in range(4):
            k2 = (k + 1) % 4
            nx = -py[..., k2] + py[..., k]
            ny = px[..., k2] - px[..., k]
            norm = np.sqrt(dot2(nx, ny, nx, ny))
            nx, ny = nx / norm, ny / norm
            proj_a = dot2(ax_, ay_, nx[..., None], ny[..., None])
            proj_b = dot2(bx_, by_, nx[..., None], ny[..., None])
            min_a, max_a = proj_a.min(axis=-1), proj_a.max(axis=-1)
            min_b, max_b = proj_b.min(axis=-1), proj_b.max(axis=-1)
            intersecting &= ~(_interval_distance(min_a, max_a, min_b, max_b) > 0)
            vp = dot2(nx, ny, dxv, dyv)
            min_a = np.where(vp < 0, min_a + vp, min_a)
            max_a = np.where(vp < 0, max_a, max_a + vp)
            dist = _interval_distance(min_a, max_a, min_b, max_b)
            will &= ~(dist > 0)
            better = np.abs(dist) < best
            sign = np.where(dot2(cdx, cdy, nx, ny) > 0, 1.0, -1.0)
            best = np.where(better, np.abs(dist), best)
            tx = np.where(better, sign * nx, tx)
            ty = np.where(better, sign * ny, ty)
    return intersecting, will, best * tx, best * ty
