"""Q-networks: an MLP helper, a dueling head (eq. 7), a conv Q-net for frame stacks, an MLP Q-net.

>>> import torch
>>> net = MLPQNet(obs_dim=3, n_actions=4, hidden=(16,), dueling=True)
>>> net(torch.zeros(2, 3)).shape
torch.Size([2, 4])
>>> conv = ConvQNet((4, 84, 84), n_actions=5)
>>> conv(torch.zeros(1, 4, 84, 84, dtype=torch.uint8)).shape
torch.Size([1, 5])
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from .kernels import StridedConv2d


def default_device() -> torch.device:
    """CUDA when present, else CPU (never hard-coded, so Colab's GPU is used as it is)."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def mlp(
    sizes: Sequence[int], activation: type[nn.Module] = nn.ReLU, dropout: float = 0.0
) -> nn.Sequential:
    """Linear layers of the given sizes with ``activation`` between them (none after the last),
    each activation followed by ``nn.Dropout(dropout)`` when ``dropout > 0``.

    >>> mlp([3, 8, 2])
    Sequential(
      (0): Linear(in_features=3, out_features=8, bias=True)
      (1): ReLU()
      (2): Linear(in_features=8, out_features=2, bias=True)
    )
    """
    if len(sizes) < 2:
        raise ValueError(f"mlp needs at least input and output sizes, got {list(sizes)}")
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(activation())
            if dropout > 0:
                layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


class DuelingHead(nn.Module):
    """Q(s,a) = V(s) + A(s,a) - mean_a' A(s,a')  (eq. 7): value and advantage streams.

    The mean is over actions only (dim 1), per sample; averaging over the batch too is a known bug.
    """

    def __init__(
        self, in_features: int, n_actions: int, hidden: Sequence[int] = (), dropout: float = 0.0
    ):
        super().__init__()
        self.value = mlp([in_features, *hidden, 1], dropout=dropout)
        self.advantage = mlp([in_features, *hidden, n_actions], dropout=dropout)

    def combine(self, value: torch.Tensor, advantage: torch.Tensor) -> torch.Tensor:
        """Eq. 7 on given streams: value (B, 1), advantage (B, A) -> Q (B, A)."""
        return value + advantage - advantage.mean(dim=1, keepdim=True)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.combine(self.value(features), self.advantage(features))


def _head(
    in_features: int, n_actions: int, hidden: Sequence[int], dueling: bool, dropout: float = 0.0
) -> nn.Module:
    if dueling:
        return DuelingHead(in_features, n_actions, hidden, dropout)
    return mlp([in_features, *hidden, n_actions], dropout=dropout)


class MLPQNet(nn.Module):
    """Q-net for vector observations: an MLP trunk-and-head, plain or dueling.

    With ``dueling`` the hidden layers are split into the two streams (as in Wang et al., 2016).
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        hidden: Sequence[int] = (64, 64),
        dueling: bool = False,
        dropout: float = 0.0,
    ):
        super().__init__()
        self.head = _head(obs_dim, n_actions, hidden, dueling, dropout)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(obs.float().flatten(1))


def scale_pixels(obs: torch.Tensor) -> torch.Tensor:
    """uint8 pixels to float32 in [0, 1] (other dtypes unchanged): replay stores bytes, the
    conv nets see [0, 1]. Idempotent, so a caller that feeds one batch to two nets can scale
    it once (:meth:`dqnlib.agent.DQNAgent.update`) and get bit for bit the same Q-values."""
    return obs.float().div_(255.0) if obs.dtype == torch.uint8 else obs


class ConvQNet(nn.Module):
    """Q-net for stacked images: conv trunk (configurable) -> flatten -> MLP or dueling head.

    Accepts ``(C, H, W)`` observations (e.g. a grayscale frame stack) or ``(S, H, W, 3)`` stacks of
    RGB frames, which are folded to ``3S`` channels (frame by frame, colour within frame). Built
    for ``(S, H, W, 3)``, it also takes batches of the same stacks channel-first,
    ``(B, S, 3, H, W)`` (``FrameReplayBuffer(channels_first=True)``'s), which fold without a
    copy; both give the same Q-values. uint8 pixels are scaled to [0, 1] inside the net, so
    replay can keep 1 byte per pixel.
    """

    def __init__(
        self,
        obs_shape: Sequence[int],
        n_actions: int,
        conv: Sequence[Sequence[int]] = ((32, 8, 4), (64, 4, 2), (64, 3, 1)),
        hidden: Sequence[int] = (512,),
        dueling: bool = False,
        dropout: float = 0.0,
    ):
        super().__init__()
        obs_shape = tuple(obs_shape)
        self._stack_chw: tuple[int, ...] | None = None  # RGB stacks: their channel-first form
        if len(obs_shape) == 3:
            channels, height, width = obs_shape
        elif len(obs_shape) == 4:
            stack, height, width, rgb = obs_shape
            channels = stack * rgb
            self._stack_chw = (stack, rgb, height, width)
        else:
            raise ValueError(f"ConvQNet needs (C,H,W) or (S,H,W,C) observations, got {obs_shape}")
        self.obs_shape = obs_shape
        layers: list[nn.Module] = []
        c_in = channels
        for i, (c_out, kernel, stride) in enumerate(conv):
            # the first layer's weight gradient is oneDNN's slow case (dqnlib.kernels)
            kind = StridedConv2d if i == 0 else nn.Conv2d
            layers += [kind(c_in, c_out, kernel, stride), nn.ReLU()]
            c_in = c_out
        layers.append(nn.Flatten())
        self.trunk = nn.Sequential(*layers)
        try:
            with torch.no_grad():
                n_features = self.trunk(torch.zeros(1, channels, height, width)).shape[1]
        except RuntimeError:  # a kernel larger than what the layers before it left
            raise ValueError(
                f"conv={[tuple(c) for c in conv]} does not fit {height}x{width} observations: "
                "a layer's kernel is larger than its input; use a larger frame (resize) or "
                "fewer, smaller or less strided layers"
            ) from None
        self.n_features = n_features
        self.head = _head(n_features, n_actions, hidden, dueling, dropout)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        obs = scale_pixels(obs)
        if obs.dim() == 5 and tuple(obs.shape[1:]) == self._stack_chw:  # (B, S, 3, H, W)
            obs = obs.flatten(1, 2)  # a view of contiguous frames
        elif obs.dim() == 5:  # (B, S, H, W, 3) -> (B, 3S, H, W): a transposing copy
            b, s, h, w, c = obs.shape
            obs = obs.permute(0, 1, 4, 2, 3).reshape(b, s * c, h, w)
        # channels_last (NHWC) was tried and measured no faster here (bench/learner_update.py).
        return self.head(self.trunk(obs))


class PoseMapQNet(nn.Module):
    """Q-net for a pose followed by a flattened square local map (``PoseAndLocalMapInline``):
    conv layers over the map (as a 1-channel image, 'same' padding), their features
    concatenated with the pose, then an MLP or dueling head. Replay keeps the flat vector.

    >>> net = PoseMapQNet(3 + 11 * 11, 5, conv=((8, 3, 1), (8, 3, 2)), hidden=(16,))
    >>> net.map_size, net.n_features, net(torch.zeros(2, 124)).shape
    (11, 291, torch.Size([2, 5]))
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        conv: Sequence[Sequence[int]],
        hidden: Sequence[int] = (128, 128),
        dueling: bool = False,
        pose_dim: int = 3,
        dropout: float = 0.0,
    ):
        super().__init__()
        n = round((obs_dim - pose_dim) ** 0.5) if obs_dim > pose_dim else 0
        if n < 1 or n * n != obs_dim - pose_dim:
            raise ValueError(
                f"map_conv needs an observation of {pose_dim} pose values and a square map "
                f"(3 + n*n entries, e.g. 124 for n = 11), got {obs_dim} entries"
            )
        self.pose_dim, self.map_size = pose_dim, n
        layers: list[nn.Module] = []
        c_in = 1
        for c_out, kernel, stride in conv:
            layers += [nn.Conv2d(c_in, c_out, kernel, stride, padding=kernel // 2), nn.ReLU()]
            c_in = c_out
        layers.append(nn.Flatten())
        self.trunk = nn.Sequential(*layers)
        with torch.no_grad():
            n_map = self.trunk(torch.zeros(1, 1, n, n)).shape[1]
        self.n_features = pose_dim + n_map
        self.head = _head(self.n_features, n_actions, hidden, dueling, dropout)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.float().flatten(1)
        pose, grid = obs[:, : self.pose_dim], obs[:, self.pose_dim :]
        grid = grid.reshape(-1, 1, self.map_size, self.map_size)  # row-major, as the env flattens
        return self.head(torch.cat([pose, self.trunk(grid)], dim=1))


def build_qnet(
    obs_shape: Sequence[int],
    n_actions: int,
    conv: Sequence[Sequence[int]],
    hidden: Sequence[int],
    dueling: bool,
    map_conv: Sequence[Sequence[int]] = (),
    dropout: float = 0.0,
) -> nn.Module:
    """A ConvQNet for image stacks ((C, H, W) or (S, H, W, 3)); for vectors a PoseMapQNet if
    ``map_conv`` is given, else an MLPQNet on the flattened observation (a 2-D observation is
    treated as a vector, not as one image).

    >>> type(build_qnet((3,), 2, (), (8,), False)).__name__
    'MLPQNet'
    >>> type(build_qnet((12,), 2, (), (8,), False, map_conv=((4, 3, 1),))).__name__
    'PoseMapQNet'
    """
    obs_shape = tuple(obs_shape)
    if len(obs_shape) >= 3:
        if map_conv:
            raise ValueError(f"map_conv is for pose + local map vectors, not images {obs_shape}")
        return ConvQNet(obs_shape, n_actions, conv, hidden, dueling, dropout)
    dim = 1
    for d in obs_shape:
        dim *= d
    if map_conv:
        return PoseMapQNet(dim, n_actions, map_conv, hidden, dueling, dropout=dropout)
    return MLPQNet(dim, n_actions, hidden, dueling, dropout)


def layer_table(net: nn.Module, obs_shape: Sequence[int]) -> list[dict[str, object]]:
    """One row per leaf layer: name, type, output shape and parameter count (for notebooks/report).

    >>> rows = layer_table(MLPQNet(3, 2, hidden=(4,)), (3,))
    >>> [(r["layer"], r["output"], r["params"]) for r in rows]
    [('head.0', (1, 4), 16), ('head.1', (1, 4), 0), ('head.2', (1, 2), 10)]
    """
    rows: list[dict[str, object]] = []
    hooks = []
    for name, module in net.named_modules():
        if len(list(module.children())) == 0:

            def hook(mod, _inp, out, name=name):
                rows.append(
                    {
                        "layer": name,
                        "type": type(mod).__name__,
                        "output": tuple(out.shape),
                        "params": sum(p.numel() for p in mod.parameters()),
                    }
                )

            hooks.append(module.register_forward_hook(hook))
    try:
        with torch.no_grad():
            device = next(net.parameters()).device
            net(torch.zeros(1, *obs_shape, device=device))
    finally:
        for h in hooks:
            h.remove()
    return rows
