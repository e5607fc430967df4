"""Q-networks and the actor-critic (paper, section "Deep MARL architecture for Social driving").

- ``Conv3DQ`` (default): a 3D CNN over the stack of VelocityMaps (channels, frames, H, W) as the
  feature extractor, then a fully connected head with one Q value per meta-action.
- ``Conv2DQ`` (baseline): a 2D CNN on the latest frame only (channels, H, W).
- ``MLPQ`` (baseline): an MLP on kinematic features (``velocity_map.kinematic_features``).
- ``ActorCritic`` (baseline A2C): the Conv3D feature extractor with a policy and a value head.

The convolution stacks end with adaptive pooling so the same layer sizes serve any grid
(128 x 16 default, 512 x 64 paper); a checkpoint still records its grid and is refused on another.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

N_ACTIONS = 5
ARCHITECTURES = ("conv3d", "conv2d", "mlp")
DEVICES = ("auto", "cpu", "cuda")


def resolve_device(device: str | torch.device | None = "auto") -> torch.device:
    """``auto`` -> CUDA when present, else the CPU; ``cpu``; ``cuda`` (refused when absent).

    >>> resolve_device("cpu")
    device(type='cpu')
    """
    if isinstance(device, torch.device):
        return device
    name = "auto" if device is None else str(device)
    if name not in DEVICES and not name.startswith("cuda:"):
        raise ValueError(f"device={name!r} is not accepted; accepted: {', '.join(DEVICES)}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device={name!r} but no CUDA device is available (torch {torch.__version__}); "
                         "use --device cpu or auto")
    return torch.device(name)


def on_device(net: nn.Module, device: torch.device) -> nn.Module:
    """``net`` moved to ``device``; 3-D convolutions on the CPU get channels-last weights, the
    layout in which oneDNN's Conv3D trains about twice as fast (same values, other strides)."""
    net = net.to(device)
    if device.type == "cpu" and any(isinstance(m, nn.Conv3d) for m in net.modules()):
        net = net.to(memory_format=torch.channels_last_3d)
    return net


class Conv3DFeatures(nn.Module):
    """(B, C, F, H, W) -> (B, features).

    First layer: stride 2 over frames, 1 across the road (lanes are 2-3 cells and must stay
    apart), ``stride_along`` along it with a kernel of ``kernel_along`` >= the stride so no cell
    is skipped. The default 5 / 4 (6.25 m / 5 m, one car length, at the default grid) costs about
    half the forward time of 3 / 2 at the same accuracy of positions one layer up.
    """

    def __init__(self, in_channels: int = 5, width: int = 8, features: int = 256,
                 kernel_along: int = 5, stride_along: int = 4):
        super().__init__()
        # In-place ReLUs: no extra activation tensors (autograd keeps what it needs: a ReLU's output).
        self.body = nn.Sequential(
            nn.Conv3d(in_channels, width, kernel_size=(3, 3, kernel_along), stride=(2, 1, stride_along),
                      padding=(1, 1, kernel_along // 2)), nn.ReLU(inplace=True),
            nn.Conv3d(width, 2 * width, kernel_size=3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.Conv3d(2 * width, 2 * width, kernel_size=3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.AdaptiveAvgPool3d((1, 2, 8)),
            nn.Flatten(),
            nn.Linear(2 * width * 16, features), nn.ReLU(inplace=True),
        )
        self.features = features

    def forward(self, x):
        return self.body(x)


class Conv3DQ(nn.Module):
    def __init__(self, in_channels: int = 5, width: int = 8, features: int = 256,
                 kernel_along: int = 5, stride_along: int = 4):
        super().__init__()
        self.torso = Conv3DFeatures(in_channels, width, features, kernel_along, stride_along)
        self.head = nn.Linear(features, N_ACTIONS)

    def forward(self, x):
        return self.head(self.torso(x))


def twin_q(a: nn.Module, b: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(a(x), b(x))`` for two Q-networks on the same input (double DQN: online and target on s').

    For two ``Conv3DQ`` the first convolutions, which cost most of the pass, run as one with the
    output channels of both (2 x 8): oneDNN's kernels fill 16-float vector registers, so 16
    channels cost about what 8 do. Each output channel is the same sum as before."""
    if isinstance(a, Conv3DQ) and isinstance(b, Conv3DQ):
        ca, cb = a.torso.body[0], b.torso.body[0]
        same = all(getattr(ca, k) == getattr(cb, k) for k in ("in_channels", "out_channels", "kernel_size",
                                                                "stride", "padding", "dilation", "groups"))
        if same and ca.bias is not None and cb.bias is not None:
            y = F.conv3d(x, torch.cat([ca.weight, cb.weight]), torch.cat([ca.bias, cb.bias]), ca.stride, ca.padding)
            w = ca.out_channels
            return a.head(a.torso.body[1:](y[:, :w])), b.head(b.torso.body[1:](y[:, w:]))
    return a(x), b(x)


class Conv2DQ(nn.Module):
    """Uses the latest frame of the stack: input (B, C, F, H, W), reads x[:, :, -1]."""

    def __init__(self, in_channels: int = 5, width: int = 8, features: int = 256):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, width, kernel_size=3, stride=(1, 2), padding=1), nn.ReLU(),
            nn.Conv2d(width, 2 * width, kernel_size=3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, kernel_size=3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d((2, 8)), nn.Flatten(),
            nn.Linear(2 * width * 16, features), nn.ReLU(), nn.Linear(features, N_ACTIONS),
        )

    def forward(self, x):
        return self.body(x[:, :, -1] if x.dim() == 5 else x)


class MLPQ(nn.Module):
    """Input (B, rows, 7) kinematic features, flattened."""

    def __init__(self, in_features: int, hidden: int = 256):
        super().__init__()
        self.body = nn.Sequential(nn.Flatten(), nn.Linear(in_features, hidden), nn.ReLU(),
                                  nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, N_ACTIONS))

    def forward(self, x):
        return self.body(x)


class ActorCritic(nn.Module):
    """Conv3D features -> (policy logits (B, 5), state value (B,))."""

    def __init__(self, in_channels: int = 5, width: int = 8, features: int = 256,
                 kernel_along: int = 5, stride_along: int = 4):
        super().__init__()
        self.torso = Conv3DFeatures(in_channels, width, features, kernel_along, stride_along)
        self.policy = nn.Linear(features, N_ACTIONS)
        self.value = nn.Linear(features, 1)

    def forward(self, x):
        h = self.torso(x)
        return self.policy(h), self.value(h).squeeze(-1)


def make_q_network(architecture: str, obs_shape: tuple[int, ...], width: int = 8, features: int = 256,
                   kernel_along: int = 5, stride_along: int = 4, device: str | torch.device | None = None) -> nn.Module:
    """The Q-network of ``architecture`` for observations of ``obs_shape`` (without batch); with a
    ``device``, moved there (``on_device``). The weights are drawn on the CPU first, so a seed
    gives the same initial network on every device."""
    if architecture == "conv3d":
        net = Conv3DQ(obs_shape[0], width, features, kernel_along, stride_along)
    elif architecture == "conv2d":
        net = Conv2DQ(obs_shape[0], width, features)
    elif architecture == "mlp":
        n = 1
        for s in obs_shape:
            n *= int(s)
        net = MLPQ(n, features)
    else:
        raise ValueError(f"unknown architecture {architecture!r}; accepted: {', '.join(ARCHITECTURES)}")
    return net if device is None else on_device(net, resolve_device(device))
