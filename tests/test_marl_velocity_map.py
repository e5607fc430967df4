import math

import numpy as np
import pytest
from test_marl_support import make_state

from socialdrive.marl.velocity_map import (
    CHANNELS,
    FrameStack,
    VelocityMapConfig,
    in_perception,
    kinematic_features,
    render,
    speed_to_pixel,
)


def test_log_mapping_formula_threshold_and_clipping():
    z = speed_to_pixel([0.0, 0.5, 2.0, 10.0, 1e6], alpha=1.0, beta=0.3, v0=1.0)
    assert z[0] == 1.0 and z[1] == 1.0  # below v0 the log term is switched off
    assert z[2] == pytest.approx(1 - 0.3 * math.log(2.0))
    assert z[3] == pytest.approx(1 - 0.3 * math.log(10.0))
    assert z[4] == 0.0  # clipped to [0, 1]
    assert speed_to_pixel(-2.0, 1.0, 0.3, 1.0) == speed_to_pixel(2.0, 1.0, 0.3, 1.0)  # |v_rel|
    # alpha and v0 matter: alpha=2 doubles the argument of the log
    assert speed_to_pixel(2.0, alpha=2.0, beta=0.3, v0=1.0) == pytest.approx(1 - 0.3 * math.log(4.0))
    assert speed_to_pixel(2.0, alpha=1.0, beta=0.3, v0=5.0) == 1.0


def _cell(cfg, dx, dy):
    W, H = cfg.resolution
    col = int((dx + cfg.extent[0] * cfg.see_behind) / (cfg.extent[0] / W))
    row = int((dy + cfg.extent[1] / 2) / (cfg.extent[1] / H))
    return row, col


def test_channels_positions_and_values():
    cfg = VelocityMapConfig()
    # ego AV at x=200 lane 1, an HV 30 m ahead in lane 0 slower by 5 m/s, an AV 20 m behind in
    # lane 2 at the same speed, the mission HV 40 m ahead in lane 2, an HV far out of range.
    s = make_state(
        [200, 230, 180, 240, 600],
        [4, 0, 8, 8, 4],
        [25, 20, 25, 27, 25],
        [True, False, True, False, False],
        is_mission=[False, False, False, True, False],
    )
    f = render(s, cfg)
    assert f.shape == (1, 2, len(CHANNELS), cfg.resolution[1], cfg.resolution[0])
    ego = f[0, 0]
    r, c = _cell(cfg, 0, 0)
    assert ego[0, r, c] == 1.0 and ego[0].sum() > 0
    r, c = _cell(cfg, 30, -4)
    assert ego[1, r, c] == pytest.approx(speed_to_pixel(-5.0), abs=1e-6)
    r, c = _cell(cfg, -20, 4)
    assert ego[2, r, c] == pytest.approx(1.0)  # same speed -> 1
    r, c = _cell(cfg, 40, 4)
    assert ego[3, r, c] == pytest.approx(speed_to_pixel(2.0), abs=1e-6)
    assert ego[1, r, c] == pytest.approx(speed_to_pixel(2.0), abs=1e-6)  # the mission HV is an HV too
    # the ego does not appear in the AV channel, the far HV nowhere
    assert ego[2, _cell(cfg, 0, 0)[0], _cell(cfg, 0, 0)[1]] == 0.0
    assert not in_perception(s, cfg)[0, 0, 4]
    assert (f[0, 1, 0] > 0).sum() == (ego[0] > 0).sum()  # the other AV's own attention map


def test_see_behind_and_extent_move_the_grid():
    s = make_state([200, 190], [4, 4], [25, 25], [True, False])
    behind_none = render(s, VelocityMapConfig(see_behind=0.0))
    assert behind_none[0, 0, 1].sum() == 0.0  # a vehicle behind is invisible
    assert render(s, VelocityMapConfig(see_behind=0.25))[0, 0, 1].sum() > 0
    small = VelocityMapConfig(resolution=(32, 8), extent=(80.0, 16.0))
    assert render(s, small).shape[-2:] == (8, 32)


def test_road_layout_channel_marks_the_merge_lane_where_it_exists():
    cfg = VelocityMapConfig()
    s = make_state([200, 600], [8, 8], [25, 25], [True, False])  # ego on the rightmost main lane
    road = render(s, cfg)[0, 0, 4]
    r_main, c = _cell(cfg, 0, 0)
    r_aux, _ = _cell(cfg, 0, 4)
    assert road[r_main, c] == 1.0 and road[r_aux, c] == 0.5  # on-ramp at x=200 (ramp_start..aux_end)
    far = make_state([500, 600], [8, 8], [25, 25], [True, False])  # past aux_end=400: no aux lane
    assert render(far, cfg)[0, 0, 4][r_aux, _cell(cfg, 0, 0)[1]] == 0.0
    # the top row lies 12 m left of the ego (lane 2), i.e. left of lane 0: off the road
    assert render(s, cfg)[0, 0, 4][0].max() == 0.0


def test_frame_stack_is_oldest_first():
    cfg = VelocityMapConfig(frames=3, resolution=(16, 4), extent=(40.0, 8.0))
    st = FrameStack(1, 1, cfg)
    for k in range(4):
        out = st.push(np.full((1, 1, 5, 4, 16), float(k), dtype=np.float32))
    assert out.shape == (1, 1, 5, 3, 4, 16)
    assert out[0, 0, 0, :, 0, 0].tolist() == [1.0, 2.0, 3.0]
    st.reset()
    assert st.stack.sum() == 0


@pytest.mark.parametrize("field, value", [("see_behind", 1.5), ("beta", 0), ("resolution", (1, 16))])
def test_config_validation_names_the_parameter(field, value):
    with pytest.raises(ValueError, match=field):
        VelocityMapConfig(**{field: value})


def test_kinematic_features_nearest_first():
    s = make_state([200, 260, 220, 900], [4, 4, 0, 4], [25, 20, 30, 25], [True, False, False, False])
    f = kinematic_features(s, VelocityMapConfig(), k_nearest=3)
    assert f.shape == (1, 1, 4, 7)
    assert f[0, 0, 1, 0] == pytest.approx(20 / 160)  # nearest: 20 m ahead
    assert f[0, 0, 2, 0] == pytest.approx(60 / 160)
    assert f[0, 0, 3].tolist() == [0.0] * 7  # the far vehicle is outside the perception range
