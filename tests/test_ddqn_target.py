"""``marl.ddqn.td_loss``: the double-DQN target and loss, by hand.

Target = r + gamma Q_target(s', argmax_a Q_online(s', a)) (1 - done); loss = mean (Target - Q_online(s, a))^2.
"""

import pytest
import torch
from torch import nn

from socialdrive.marl.ddqn import td_loss
from socialdrive.marl.networks import make_q_network


def _linear(rows):
    """Q(s) = W s: a network whose values are easy to work out by hand."""
    net = nn.Linear(2, 3, bias=False)
    with torch.no_grad():
        net.weight.copy_(torch.tensor(rows, dtype=torch.float64))
    return net.double()


ONLINE = [[1.0, 0.0], [0.0, 2.0], [-1.0, 1.0]]
TARGET = [[3.0, 0.0], [0.0, 1.5], [5.0, 5.0]]
GAMMA = 0.5
# transition  s       a  r     s'      done | Q_online(s, a) | Q_online(s')  argmax | Q_target(s')  at argmax
# 1           (1, 0)  0  1     (0, 1)  0    | 1              | [0, 2, 1]     1      | [0, 1.5, 5]   1.5
# 2           (0, 1)  2  -1    (1, 0)  1    | 1              | (terminal: the target is r)
# 3           (1, 1)  1  1     (1, 2)  0    | 2              | [1, 4, 1]     1      | [3, 3, 15]    3
BATCH = (
    torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], dtype=torch.float64),
    torch.tensor([0, 2, 1]),
    torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64),
    torch.tensor([[0.0, 1.0], [1.0, 0.0], [1.0, 2.0]], dtype=torch.float64),
    torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64),
)
# Targets: 1 + 0.5 * 1.5 = 1.75;  -1;  1 + 0.5 * 3 = 2.5.
# Errors (target - Q): 0.75, -2, 0.5;  squares 0.5625, 4, 0.25;  mean 4.8125 / 3.
LOSS = 4.8125 / 3
# Other rules give other values on this batch: plain DQN (max_a Q_target(s', a)): targets 3.5, -1, 8.5,
# loss (6.25 + 4 + 42.25) / 3; the online network alone: targets 2, -1, 3, loss (1 + 4 + 1) / 3;
# ignoring done: the second target 0.5 instead of -1.


def test_td_loss_is_the_double_dqn_target_by_hand():
    online, target = _linear(ONLINE), _linear(TARGET)
    loss = td_loss(online, target, BATCH, GAMMA)
    assert loss.item() == pytest.approx(LOSS, abs=1e-12)
    assert loss.item() != pytest.approx((6.25 + 4 + 42.25) / 3) and loss.item() != pytest.approx(2.0)


def test_td_loss_gradient_flows_through_q_of_s_a_only():
    """d loss / d W_online[a] = 2 / N (Q - Target) s for each transition; the target is a constant
    (no gradient into the target network, none through Q_online(s'))."""
    online, target = _linear(ONLINE), _linear(TARGET)
    td_loss(online, target, BATCH, GAMMA).backward()
    # rows: a = 0 from transition 1 (Q - T = -0.75, s = (1, 0)); a = 1 from transition 3 (-0.5, (1, 1));
    # a = 2 from transition 2 (2, (0, 1)); each times 2 / 3
    want = torch.tensor([[-0.5, 0.0], [-1 / 3, -1 / 3], [0.0, 4 / 3]], dtype=torch.float64)
    torch.testing.assert_close(online.weight.grad, want, rtol=0, atol=1e-12)
    assert target.weight.grad is None


def test_td_loss_of_the_conv3d_network_uses_the_same_target():
    """The default network (whose online and target passes on s' run fused, ``marl.networks.twin_q``)
    gives the loss of the formula evaluated with each network on its own."""
    torch.manual_seed(0)
    shape = (5, 3, 8, 32)
    online, target = make_q_network("conv3d", shape), make_q_network("conv3d", shape)
    n = 6
    obs, nxt = torch.rand(n, *shape), torch.rand(n, *shape)
    action = torch.tensor([0, 1, 2, 3, 4, 1])
    reward = torch.tensor([1.0, -1.0, 0.5, 0.0, 2.0, -0.5])
    done = torch.tensor([0.0, 1.0, 0.0, 0.0, 1.0, 0.0])
    with torch.no_grad():
        q = online(obs)[torch.arange(n), action]
        best = online(nxt).argmax(dim=1)
        want_target = reward + 0.95 * (1 - done) * target(nxt)[torch.arange(n), best]
        want = ((want_target - q) ** 2).mean()
    got = td_loss(online, target, (obs, action, reward, nxt, done), 0.95)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
