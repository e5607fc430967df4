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

from socialdrive.traffic.checks import check_choice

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
        raise ValueError(
            f"device={name!r} but no CUDA device is available (torch {torch.__version__}); use --device cpu or auto"
        )
    return torch.device(name)


def on_device(net: nn.Module, device: torch.device) -> nn.Module:
    """``net`` moved to ``device``. The weights keep the default layout: on the CPU, oneDNN runs a
    Conv3D channels-last when its input is (the replay batches, ``marl.replay``; about 2x faster
    to train) and in the default layout otherwise (acting on the env's stacks, faster there);
    channels-last weights would force the slower layout on the latter."""
    return net.to(device)


class Conv3DFeatures(nn.Module):
    """(B, C, F, H, W) -> (B, features).

    First layer: stride 2 over frames, 1 across the road (lanes are 2-3 cells and must stay
    apart), ``stride_along`` along it with a kernel of ``kernel_along`` >= the stride so no cell
    is skipped. The default 5 / 4 (6.25 m / 5 m, one car length, at the default grid) costs about
    half the forward time of 3 / 2 at the same accuracy of positions one layer up.
    """

    def __init__(
        self, in_channels: int = 5, width: int = 8, features: int = 256, kernel_along: int = 5, stride_along: int = 4
    ):
        super().__init__()
        # In-place ReLUs: no extra activation tensors (autograd keeps what it needs: a ReLU's output).
        self.body = nn.Sequential(
            nn.Conv3d(
                in_channels,
                width,
                kernel_size=(3, 3, kernel_along),
                stride=(2, 1, stride_along),
                padding=(1, 1, kernel_along // 2),
            ),
            nn.ReLU(inplace=True),
            nn.Conv3d(width, 2 * width, kernel_size=3, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv3d(2 * width, 2 * width, kernel_size=3, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.AdaptiveAvgPool3d((1, 2, 8)),
            nn.Flatten(),
            nn.Linear(2 * width * 16, features),
            nn.ReLU(inplace=True),
        )
        self.features = features

    def forward(self, x):
        if x.shape[0] == 1 and _onednn_inference(x):
            return _forward_onednn(self.body, x)
        return self.body(x)


def _onednn_inference(x: torch.Tensor) -> bool:
    """Whether ``x`` is a CPU float32 batch evaluated without autograd, where oneDNN is available."""
    return (
        x.device.type == "cpu"
        and x.dtype == torch.float32
        and not torch.is_grad_enabled()
        and torch.backends.mkldnn.is_available()
        and torch.backends.mkldnn.enabled
    )


def _forward_onednn(body: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``body(x)`` with every Conv3d run by oneDNN. For a batch of one, torch's own choice for these
    kernels is its im2col convolution (about 1.1 ms a pass at 128 x 16 here, against 0.7 ms with
    oneDNN); from two on torch picks oneDNN itself. The same sums, in another order."""
    for m in body:
        if isinstance(m, nn.Conv3d) and m.padding_mode == "zeros" and not isinstance(m.padding, str):
            x = torch.ops.aten.mkldnn_convolution(x, m.weight, m.bias, m.padding, m.stride, m.dilation, m.groups)
        else:
            x = m(x)
    return x


class _OnConv3DFeatures(nn.Module):
    """A ``Conv3DFeatures`` torso (arguments as there) under a subclass's linear ``HEADS`` (attribute
    name -> outputs), made after it in that order (so a seed draws the torso's weights first, then
    the heads')."""

    HEADS: dict[str, int] = {}

    def __init__(
        self, in_channels: int = 5, width: int = 8, features: int = 256, kernel_along: int = 5, stride_along: int = 4
    ):
        super().__init__()
        self.torso = Conv3DFeatures(in_channels, width, features, kernel_along, stride_along)
        for name, outputs in self.HEADS.items():
            setattr(self, name, nn.Linear(self.torso.features, outputs))


class Conv3DQ(_OnConv3DFeatures):
    HEADS = {"head": N_ACTIONS}

    def forward(self, x):
        return self.head(self.torso(x))


def twin_q(a: nn.Module, b: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(a(x), b(x))`` for two Q-networks on the same input (double DQN: online and target on s').

    Two ``Conv3DQ`` run their convolution stacks as one: the first convolution with the output
    channels of both (2 x 8: oneDNN's kernels fill 16-float vector registers, so 16 channels cost
    about what 8 do), the next ones as grouped convolutions (group 1: ``a``'s channels, group 2:
    ``b``'s), then the fully connected layers apart. Each output is the same sum as ``a(x)``,
    ``b(x)``; about 0.6x their time at the default grid. Other networks: ``a(x), b(x)``.
    """
    if not (isinstance(a, Conv3DQ) and isinstance(b, Conv3DQ)) or len(a.torso.body) != len(b.torso.body):
        return a(x), b(x)
    y, first = x, True
    for i, (ma, mb) in enumerate(zip(a.torso.body, b.torso.body)):
        if isinstance(ma, nn.Conv3d) and isinstance(mb, nn.Conv3d):
            if ma.weight.shape != mb.weight.shape or ma.bias is None or mb.bias is None or ma.groups != 1:
                return a(x), b(x)
            y = F.conv3d(
                y,
                torch.cat([ma.weight, mb.weight]),
                torch.cat([ma.bias, mb.bias]),
                ma.stride,
                ma.padding,
                ma.dilation,
                groups=1 if first else 2,
            )
            first = False
        elif isinstance(ma, nn.ReLU):
            y = F.relu_(y) if not torch.is_grad_enabled() else F.relu(y)
        elif isinstance(ma, nn.AdaptiveAvgPool3d):
            y = F.adaptive_avg_pool3d(y, ma.output_size)
        else:  # from the first layer that mixes channels on, each network alone
            h = y.shape[1] // 2
            rest_a, rest_b = a.torso.body[i:], b.torso.body[i:]
            return a.head(rest_a(y[:, :h])), b.head(rest_b(y[:, h:]))
    h = y.shape[1] // 2
    return a.head(y[:, :h]), b.head(y[:, h:])


def multiply_accumulates(net: nn.Module, obs_shape: tuple[int, ...]) -> dict[str, int]:
    """Multiply-adds of one forward pass of ``net`` on one observation of ``obs_shape`` (no batch),
    counted from the layers' output sizes (a forward pass on zeros, on the network's device):

    - a convolution: ``out_elements * (in_channels / groups) * kernel_volume``;
    - a linear layer: ``in_features * out_features``;
    - biases, activations and pooling are not counted (they are not multiply-adds of weights).

    Returns ``{"forward": total, "first_layer": the first such layer's}``. Backward costs follow
    from them: the weight gradient of a layer costs its forward, the input gradient too, except
    for the first layer (the observation needs none), so a pass forward and back costs
    ``3 * forward - first_layer``.

    >>> multiply_accumulates(nn.Sequential(nn.Flatten(), nn.Linear(6, 4), nn.ReLU(), nn.Linear(4, 5)), (2, 3))
    {'forward': 44, 'first_layer': 24}
    """
    counts: list[int] = []

    def count(module, _inputs, output):
        if isinstance(module, (nn.Conv1d, nn.Conv2d, nn.Conv3d)):
            kernel = 1
            for k in module.kernel_size:
                kernel *= int(k)
            counts.append(output.numel() // 2 * (module.in_channels // module.groups) * kernel)
        else:
            counts.append(module.in_features * module.out_features * (output.numel() // 2 // module.out_features))

    layers = [m for m in net.modules() if isinstance(m, (nn.Conv1d, nn.Conv2d, nn.Conv3d, nn.Linear))]
    hooks = [m.register_forward_hook(count) for m in layers]
    try:
        device = next(net.parameters()).device
        with torch.inference_mode():  # a batch of two: one would take the path that skips the modules
            net(torch.zeros(2, *obs_shape, device=device))
    finally:
        for h in hooks:
            h.remove()
    return {"forward": int(sum(counts)), "first_layer": int(counts[0]) if counts else 0}


class Conv2DQ(nn.Module):
    """Uses the latest frame of the stack: input (B, C, F, H, W), reads x[:, :, -1]."""

    def __init__(self, in_channels: int = 5, width: int = 8, features: int = 256):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, width, kernel_size=3, stride=(1, 2), padding=1),
            nn.ReLU(),
            nn.Conv2d(width, 2 * width, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(2 * width, 2 * width, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d((2, 8)),
            nn.Flatten(),
            nn.Linear(2 * width * 16, features),
            nn.ReLU(),
            nn.Linear(features, N_ACTIONS),
        )

    def forward(self, x):
        return self.body(x[:, :, -1] if x.dim() == 5 else x)


class MLPQ(nn.Module):
    """Input (B, rows, 7) kinematic features, flattened."""

    def __init__(self, in_features: int, hidden: int = 256):
        super().__init__()
        self.body = nn.Sequential(
            nn.Flatten(),
            nn.Linear(in_features, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, N_ACTIONS),
        )

    def forward(self, x):
        return self.body(x)


class ActorCritic(_OnConv3DFeatures):
    """Conv3D features -> (policy logits (B, 5), state value (B,))."""

    HEADS = {"policy": N_ACTIONS, "value": 1}

    def forward(self, x):
        h = self.torso(x)
        return self.policy(h), self.value(h).squeeze(-1)


def make_q_network(
    architecture: str,
    obs_shape: tuple[int, ...],
    width: int = 8,
    features: int = 256,
    kernel_along: int = 5,
    stride_along: int = 4,
    device: str | torch.device | None = None,
) -> nn.Module:
    """The Q-network of ``architecture`` for observations of ``obs_shape`` (without batch); with a
    ``device``, moved there (``on_device``). The weights are drawn on the CPU first, so a seed
    gives the same initial network on every device."""
    check_choice("architecture", architecture, ARCHITECTURES)
    if architecture == "conv3d":
        net = Conv3DQ(obs_shape[0], width, features, kernel_along, stride_along)
    elif architecture == "conv2d":
        net = Conv2DQ(obs_shape[0], width, features)
    else:  # mlp
        n = 1
        for s in obs_shape:
            n *= int(s)
        net = MLPQ(n, features)
    return net if device is None else on_device(net, resolve_device(device))


def make_network(learner, obs_shape: tuple[int, ...], device: str | torch.device | None = None) -> nn.Module:
    """The network a run of ``learner`` (a ``TrainConfig.learner``) trains and evaluates: A2C's
    ``ActorCritic`` or the Q-network of its architecture, sized by its ``net_*`` fields; with a
    ``device``, moved there (as ``make_q_network``)."""
    sizes = (learner.net_width, learner.net_features, learner.net_kernel_along, learner.net_stride_along)
    if learner.algorithm == "a2c":
        net = ActorCritic(obs_shape[0], *sizes)
        return net if device is None else on_device(net, resolve_device(device))
    return make_q_network(learner.architecture, obs_shape, *sizes, device=device)
