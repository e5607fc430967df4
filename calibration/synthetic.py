"""Recordings with known drivers, written in the highD format: the ground truth for the fit.

Platoons of IDM drivers (``traffic.drivers.idm_acceleration``, the simulator's definition) behind a
scripted leader whose speed wanders between ``speed_range`` (waypoints every ``leg`` seconds,
accelerations within +-2 m/s^2): a leader that slows down and speeds up is what lets the fit see
T0, d0 and the accelerations. Each lane holds one platoon at a time; platoon ``p`` drives in lane
``p % lanes`` during ``[p // lanes * duration, (p // lanes + 1) * duration)``. Half the lanes drive
towards -x (highD's ``drivingDirection`` 1), so the importer's normalisation is part of the test.

Measurement: every position gets Gaussian noise of ``noise`` metres (x and y, each frame); the
velocities written are Savitzky-Golay derivatives of the noisy positions (1 s window), as a
tracking pipeline would estimate them.

>>> rec = simulate_platoons({"moderate": DriverParams()}, n_platoons=1, platoon_size=2, duration=10.0)
>>> sorted(rec["truth"]["preset"].unique())
['leader', 'moderate']
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from socialdrive.traffic.drivers import equilibrium_gap, idm_acceleration
from socialdrive.traffic.params import FIELD_RANGES, DriverParams

LANE_WIDTH = 3.75  # [m]


def leader_speed(
    duration: float, dt: float, rng, speed_range=(4.0, 28.0), leg: float = 8.0, max_accel: float = 2.0
) -> np.ndarray:
    """(K,) leader speeds [m/s]: a random walk through waypoints, acceleration-limited."""
    n = int(round(duration / dt))
    knots = np.arange(0.0, duration + leg, leg)
    targets = rng.uniform(*speed_range, size=len(knots))
    target = np.interp(np.arange(n) * dt, knots, targets)
    v = np.empty(n)
    v[0] = target[0]
    for k in range(1, n):
        v[k] = v[k - 1] + np.clip(target[k] - v[k - 1], -max_accel * dt, max_accel * dt)
    return v


def simulate_platoon(
    drivers: list[DriverParams], v_leader: np.ndarray, dt: float, lengths: np.ndarray, rng
) -> tuple[np.ndarray, np.ndarray]:
    """(K, n + 1) true centres [m] and speeds [m/s] of the leader (column 0) and its followers.

    Followers start at their equilibrium gap for the leader's first speed (+-20 %)."""
    n = len(drivers)
    k_steps = len(v_leader)
    x = np.empty((k_steps, n + 1))
    v = np.empty((k_steps, n + 1))
    v[0] = v_leader[0]
    x[0, 0] = 0.0
    for i, p in enumerate(drivers, start=1):
        gap = float(equilibrium_gap(p, v_leader[0])) * rng.uniform(0.8, 1.2)
        x[0, i] = x[0, i - 1] - gap - (lengths[i - 1] + lengths[i]) / 2.0
    half = (lengths[:-1] + lengths[1:]) / 2.0
    for k in range(1, k_steps):
        v[k, 0] = v_leader[k]
        x[k, 0] = x[k - 1, 0] + 0.5 * (v[k - 1, 0] + v[k, 0]) * dt
        gaps = x[k - 1, :-1] - x[k - 1, 1:] - half
        a = np.array(
            [
                float(idm_acceleration(p, v[k - 1, i + 1], gaps[i], v[k - 1, i + 1] - v[k - 1, i]))
                for i, p in enumerate(drivers)
            ]
        )
        v[k, 1:] = np.maximum(v[k - 1, 1:] + a * dt, 0.0)
        x[k, 1:] = x[k - 1, 1:] + 0.5 * (v[k - 1, 1:] + v[k, 1:]) * dt
    return x, v


def simulate_platoons(
    presets: Mapping[str, DriverParams],
    n_platoons: int = 12,
    platoon_size: int = 10,
    duration: float = 60.0,
    frame_rate: float = 25.0,
    noise: float = 0.1,
    lanes: int = 3,
    seed: int = 0,
    speed_range=(4.0, 28.0),
) -> dict:
    """Simulate the recording of the module docstring.

    ``presets``: name -> DriverParams; each follower draws one uniformly. Returns
    ``{"tracks", "tracks_meta", "recording_meta", "truth"}`` (DataFrames in highD columns; ``truth``
    one row per vehicle: ``id, preset`` ("leader" for the scripted leaders) and the parameters).
    """
    import pandas as pd
    from scipy.signal import savgol_filter

    if n_platoons < 1 or platoon_size < 1:
        raise ValueError(f"n_platoons={n_platoons} and platoon_size={platoon_size} must be >= 1")
    if not frame_rate > 0:
        raise ValueError(f"frame_rate={frame_rate!r} must be > 0 Hz")
    rng = np.random.default_rng(seed)
    names = list(presets)
    dt = 1.0 / frame_rate
    k_steps = int(round(duration * frame_rate))
    window = max(5, int(round(frame_rate)) | 1)
    rows, meta, truth = [], [], []
    vid = 0
    for p in range(n_platoons):
        lane = p % (2 * lanes)
        direction = 1 if lane < lanes else 2  # 1: towards -x (upper lanes), 2: towards +x
        start = 1 + (p // (2 * lanes)) * k_steps
        picks = [names[i] for i in rng.integers(len(names), size=platoon_size)]
        drivers = [presets[n] for n in picks]
        lengths = rng.uniform(4.2, 5.0, size=platoon_size + 1)
        widths = rng.uniform(1.8, 2.0, size=platoon_size + 1)
        x, v = simulate_platoon(drivers, leader_speed(duration, dt, rng, speed_range), dt, lengths, rng)
        x = x - x[0].min() + 50.0
        y_centre = 5.0 + LANE_WIDTH * lane + LANE_WIDTH / 2.0
        frames = np.arange(start, start + k_steps)
        ids = np.arange(vid + 1, vid + platoon_size + 2)
        for i in range(platoon_size + 1):
            xn = x[:, i] + rng.normal(0.0, noise, k_steps)
            yn = y_centre + rng.normal(0.0, noise, k_steps)
            vx = savgol_filter(xn, window, 2, deriv=1, delta=dt)
            vy = savgol_filter(yn, window, 2, deriv=1, delta=dt)
            ax = savgol_filter(xn, window, 2, deriv=2, delta=dt)
            sign = -1.0 if direction == 1 else 1.0
            # highD: x, y is the upper-left corner of the box; direction 1 is mirrored through the origin.
            rows.append(
                pd.DataFrame(
                    {
                        "frame": frames,
                        "id": ids[i],
                        "x": sign * xn - lengths[i] / 2.0,
                        "y": sign * yn - widths[i] / 2.0,
                        "width": lengths[i],
                        "height": widths[i],
                        "xVelocity": sign * vx,
                        "yVelocity": sign * vy,
                        "xAcceleration": sign * ax,
                        "yAcceleration": 0.0,
                        "precedingId": ids[i - 1] if i else 0,
                        "followingId": ids[i + 1] if i < platoon_size else 0,
                        "laneId": 2 + lane,
                    }
                )
            )
            meta.append(
                {
                    "id": ids[i],
                    "width": lengths[i],
                    "height": widths[i],
                    "initialFrame": frames[0],
                    "finalFrame": frames[-1],
                    "numFrames": k_steps,
                    "class": "Car",
                    "drivingDirection": direction,
                    "numLaneChanges": 0,
                }
            )
            params = DriverParams() if i == 0 else drivers[i - 1]
            truth.append(
                {
                    "id": ids[i],
                    "preset": "leader" if i == 0 else picks[i - 1],
                    "platoon": p,
                    **{f: (np.nan if i == 0 else getattr(params, f)) for f in FIELD_RANGES},
                }
            )
        vid += platoon_size + 1
    tracks = pd.concat(rows, ignore_index=True)
    recording = pd.DataFrame(
        [
            {
                "id": 1,
                "frameRate": frame_rate,
                "duration": tracks["frame"].max() * dt,
                "numVehicles": vid,
                "numCars": vid,
                "numTrucks": 0,
            }
        ]
    )
    return {
        "tracks": tracks,
        "tracks_meta": pd.DataFrame(meta),
        "recording_meta": recording,
        "truth": pd.DataFrame(truth),
    }


def write_highd(recording: Mapping, directory: str | Path, number: int = 1) -> Path:
    """Write ``XX_tracks.csv``, ``XX_tracksMeta.csv``, ``XX_recordingMeta.csv``; returns the tracks file."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    prefix = f"{number:02d}_"
    recording["tracks"].to_csv(directory / f"{prefix}tracks.csv", index=False, float_format="%.3f")
    recording["tracks_meta"].to_csv(directory / f"{prefix}tracksMeta.csv", index=False, float_format="%.3f")
    recording["recording_meta"].to_csv(directory / f"{prefix}recordingMeta.csv", index=False)
    return directory / f"{prefix}tracks.csv"
