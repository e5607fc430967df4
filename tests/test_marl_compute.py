"""The multiply-adds the learning settings fix (marl.networks.multiply_accumulates,
marl.ddqn.gradient_step_macs): counted by hand and by torch's own FLOP counter."""

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from socialdrive.marl.ddqn import gradient_step_macs, td_loss
from socialdrive.marl.networks import make_q_network, multiply_accumulates


def test_default_conv3d_forward_by_hand():
    shape = (5, 10, 16, 128)
    layers = [
        8 * 5 * 16 * 32 * (5 * 3 * 3 * 5),  # 5 -> 8, stride (2, 1, 4), kernel (3, 3, 5)
        16 * 3 * 8 * 16 * (8 * 27),  # 8 -> 16, stride 2
        16 * 2 * 4 * 8 * (16 * 27),  # 16 -> 16, stride 2
        256 * 256,
        256 * 5,
    ]  # fully connected, Q head
    got = multiply_accumulates(make_q_network("conv3d", shape), shape)
    assert got == {"forward": sum(layers), "first_layer": layers[0]}


def test_grouped_convolution_counts_its_groups_inputs_only():
    net = nn.Sequential(nn.Conv3d(4, 8, 3, groups=2), nn.Flatten(), nn.Linear(8 * 27, 2))
    assert multiply_accumulates(net, (4, 5, 5, 5)) == {
        "forward": 8 * 27 * 2 * 27 + 8 * 27 * 2,
        "first_layer": 8 * 27 * 2 * 27,
    }


def test_gradient_step_macs_equal_torchs_flop_count_of_a_real_step():
    shape = (5, 4, 8, 32)
    online, target = make_q_network("conv3d", shape), make_q_network("conv3d", shape)
    x = torch.rand(6, *shape)
    batch = (x, torch.zeros(6, dtype=torch.long), torch.zeros(6), torch.rand(6, *shape), torch.zeros(6))
    with FlopCounterMode(display=False) as counter:
        td_loss(online, target, batch, 0.95).backward()
    assert gradient_step_macs(online, shape, 6) == counter.get_total_flops() // 2


def test_a_batch_of_one_through_onednn_equals_torchs_own_choice():
    """Acting on one observation runs the convolutions by oneDNN (marl.networks._forward_onednn);
    the Q values are those of torch's default path up to the order of the sums."""
    from socialdrive.marl.networks import _forward_onednn

    torch.manual_seed(0)
    net = make_q_network("conv3d", (5, 10, 16, 128)).eval()
    x = torch.rand(1, 5, 10, 16, 128)
    with torch.inference_mode():
        fast = net(x)
        default = net.head(net.torso.body(x))
        assert torch.equal(net.head(_forward_onednn(net.torso.body, x)), fast)
    torch.testing.assert_close(fast, default, rtol=1e-5, atol=1e-6)
    # with autograd on (training), torch's own path runs and gradients flow
    net(x).sum().backward()
    assert net.torso.body[0].weight.grad is not None
