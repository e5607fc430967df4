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


def _interval_distance(min_a, max_a, min_b, max_b):
    """``utils.interval_distance``: negative when the intervals overlap."""
    return np.where(min_a < min_b, min_b - max_a, min_a - max_b)


def rectangles_collide(xa, ya, ha, la, wa, vxa, vya, xb, yb, hb, lb, wb, vxb, vyb, dt):
    """Separating-axis test of pairs of oriented rectangles (``utils.are_polygons_intersecting``).

    Rectangle a has centre (xa, ya), heading ha, length la, width wa and velocity (vxa, vya); the
    same for b. Returns ``(intersecting, will_intersect, tx, ty)``: overlapping now; overlapping
    within ``dt`` when a sweeps by its displacement relative to b; and the translation of
    smallest magnitude that separates them (pointing from b to a), as highway-env uses for the
    impact. The axes are visited in highway-env's order (a's length axis, a's width axis, then
    b's), and the first axis of minimal |distance| gives the translation, as there.
    """
    ca, sa = np.cos(ha), np.sin(ha)
    cb, sb = np.cos(hb), np.sin(hb)
    axes = ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb))
    dxv, dyv = (vxa - vxb) * dt, (vya - vyb) * dt
    cdx, cdy = xa - xb, ya - yb
    intersecting = np.ones(np.shape(xa), dtype=bool)
    will = np.ones(np.shape(xa), dtype=bool)
    best = np.full(np.shape(xa), np.inf)
    tx = np.zeros(np.shape(xa))
    ty = np.zeros(np.shape(xa))
    for nx, ny in axes:
        # Half extent of a rectangle along unit axis n: L/2 |u.n| + W/2 |v.n|.
        ra = 0.5 * la * np.abs(ca * nx + sa * ny) + 0.5 * wa * np.abs(-sa * nx + ca * ny)
        rb = 0.5 * lb * np.abs(cb * nx + sb * ny) + 0.5 * wb * np.abs(-sb * nx + cb * ny)
        pa = xa * nx + ya * ny
        pb = xb * nx + yb * ny
        min_a, max_a, min_b, max_b = pa - ra, pa + ra, pb - rb, pb + rb
        intersecting &= _interval_distance(min_a, max_a, min_b, max_b) <= 0
        vp = nx * dxv + ny * dyv
        min_a = np.where(vp < 0, min_a + vp, min_a)
        max_a = np.where(vp < 0, max_a, max_a + vp)
        dist = _interval_distance(min_a, max_a, min_b, max_b)
        will &= dist <= 0
        better = np.abs(dist) < best
        sign = np.where(cdx * nx + cdy * ny > 0, 1.0, -1.0)
        best = np.where(better, np.abs(dist), best)
        tx = np.where(better, sign * nx, tx)
        ty = np.where(better, sign * ny, ty)
    return intersecting, will, best * tx, best * ty
