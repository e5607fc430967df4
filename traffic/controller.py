"""highway-env's ``ControlledVehicle`` / ``Vehicle`` constants (``highway_env.vehicle.controller``,
``kinematics``), which the fast backend's kernels and the safety prioritizer's planner share. A
light module: importing it loads neither backend.

>>> from socialdrive.traffic.controller import TAU_ACC, KP_A
>>> TAU_ACC * KP_A
1.0
"""

from __future__ import annotations

import numpy as np

TAU_ACC = 0.6  # [s]
TAU_HEADING = 0.2  # [s]
TAU_LATERAL = 0.6  # [s]
TAU_PURSUIT = 0.5 * TAU_HEADING
KP_A = 1.0 / TAU_ACC
KP_HEADING = 1.0 / TAU_HEADING
KP_LATERAL = 1.0 / TAU_LATERAL
MAX_STEERING_ANGLE = np.pi / 3.0
MAX_SPEED = 40.0  # [m/s], Vehicle.MAX_SPEED
MIN_SPEED = -40.0
VEHICLE_LENGTH = 5.0  # Vehicle.LENGTH: also the wheelbase of the bicycle model (LENGTH / 2 each side)
