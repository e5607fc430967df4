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

from torch import nn

N_ACTIONS = 5
ARCHITECTURES = ("conv3d", "conv2d", "mlp")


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
        self.body = nn.Sequential(
            nn.Conv3d(in_channels, width, kernel_size=(3, 3, kernel_along), stride=(2, 1, stride_along),
                      padding=(1, 1, kernel_along // 2)), nn.ReLU(),
            nn.Conv3d(width, 2 * width, kernel_size=3, stride=2, padding=1), nn.ReLU(),
            nn.Conv3d(2 * width, 2 * width, kernel_size=3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool3d((1, 2, 8)),
            nn.Flatten(),
            nn.Linear(2 * width * 16, features), nn.ReLU(),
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
                   kernel_along: int = 5, stride_along: int = 4) -> nn.Module:
    """The Q-network of ``architecture`` for observations of ``obs_shape`` (without batch)."""
    if architecture == "conv3d":
        return Conv3DQ(obs_shape[0], width, features, kernel_along, stride_along)
    if architecture == "conv2d":
        return Conv2DQ(obs_shape[0], width, features)
    if architecture == "mlp":
        n = 1
        for s in obs_shape:
            n *= int(s)
        return MLPQ(n, features)
    raise ValueError(f"unknown architecture {architecture!r}; accepted: {', '.join(ARCHITECTURES)}")
