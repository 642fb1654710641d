"""Networks: MLPs, the MNIST feature classifier, the residual forward model of the reference code, CNN
encoders, and the tabletop's pixel-action forward model and rotated fully convolutional policy."""

from __future__ import annotations

import math
from contextlib import contextmanager
from typing import Iterator

import torch
from torch import nn
from torch.nn import functional as F

LEAKY_SLOPE = 0.2  # the reference code's leaky ReLU slope


def mlp(in_dim: int, hidden: int, out_dim: int, n_hidden: int = 2, activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """`n_hidden` hidden layers of width `hidden` with `activation`, then a linear output layer."""
    layers: list[nn.Module] = []
    width = in_dim
    for _ in range(n_hidden):
        layers += [nn.Linear(width, hidden), activation()]
        width = hidden
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def one_hot_actions(act: torch.Tensor, n_actions: int) -> torch.Tensor:
    """Integer actions [B] become one-hot floats [B, n_actions]; float actions [B, n_actions] pass through.

    Passing float actions through keeps a gradient path to the policy (straight-through, paper section 4).
    """
    if act.dtype in (torch.int64, torch.int32, torch.int16, torch.uint8):
        if act.dim() != 1:
            raise ValueError(f"integer actions must have shape [B], got {tuple(act.shape)}")
        if act.numel() and (act.min() < 0 or act.max() >= n_actions):
            raise ValueError(f"actions must lie in [0, {n_actions}), got values in [{int(act.min())}, {int(act.max())}]")
        return F.one_hot(act.long(), n_actions).float()
    if act.dim() != 2 or act.shape[1] != n_actions:
        raise ValueError(f"float actions must have shape [B, {n_actions}], got {tuple(act.shape)}")
    return act


def straight_through(logits: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """A one-hot sample of Categorical(logits) [B, A] whose gradient is that of the probabilities.

    Forward: the hard sample h. Backward: d h / d logits is taken to be d softmax(logits) / d logits.
    """
    probs = F.softmax(logits, dim=-1)
    index = torch.multinomial(probs.detach(), 1, generator=generator)
    hard = torch.zeros_like(probs).scatter_(-1, index, 1.0)
    return hard + (probs - probs.detach())  # exactly `hard` forward: the bracket is zero


@contextmanager
def frozen(module: nn.Module) -> Iterator[nn.Module]:
    """Within the block `module`'s parameters take no gradient; gradients still flow through it to its inputs."""
    flags = [p.requires_grad for p in module.parameters()]
    module.requires_grad_(False)
    try:
        yield module
    finally:
        for p, flag in zip(module.parameters(), flags):
            p.requires_grad_(flag)


def glorot_init_(module: nn.Module) -> nn.Module:
    """Glorot-uniform kernels and zero biases for every dense layer of `module`: `tf.layers.dense` with no
    initializer given, which is how the authors' forward models and ICM's heads are built (their `dynamics.py`)."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            nn.init.xavier_uniform_(layer.weight)
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)
    return module


# how the dense layers of the forward models (and ICM's inverse head) start: "glorot" as the authors' TF1 code,
# "pytorch" for nn.Linear's own (Kaiming-uniform kernels, non-zero biases), as the runs made before this setting had
FORWARD_INITS = ("glorot", "pytorch")


def init_forward_model_(module: nn.Module, init: str) -> nn.Module:
    """Initialise a forward model's dense layers by one of FORWARD_INITS."""
    if init not in FORWARD_INITS:
        raise ValueError(f"unknown forward-model init {init!r}: choose one of {', '.join(FORWARD_INITS)}")
    return glorot_init_(module) if init == "glorot" else module


class ResidualForwardNet(nn.Module):
    """Forward model f(phi(s), a) -> phi(s') of the reference code, with the action at every layer.

    concat(phi, a) -> dense leaky ReLU -> `n_blocks` residual blocks
    [dense(concat(x, a)) leaky ReLU -> dense(concat(res, a)); x + res] -> dense(concat(x, a)) -> feat_dim.
    `dropout` > 0 drops hidden units after each leaky ReLU (for the dropout-disagreement baseline). Its dense
    layers start as the authors' (`init="glorot"`, `glorot_init_`).
    """

    def __init__(
        self,
        feat_dim: int,
        n_actions: int,
        hidden: int = 512,
        n_blocks: int = 4,
        dropout: float = 0.0,
        init: str = "glorot",
    ):
        super().__init__()
        self.feat_dim, self.n_actions = feat_dim, n_actions
        self.drop = nn.Dropout(dropout)  # identity at 0; the "Bayesian" baseline samples masks with it
        self.inp = nn.Linear(feat_dim + n_actions, hidden)
        self.blocks = nn.ModuleList(
            nn.ModuleList([nn.Linear(hidden + n_actions, hidden), nn.Linear(hidden + n_actions, hidden)])
            for _ in range(n_blocks)
        )
        self.out = nn.Linear(hidden + n_actions, feat_dim)
        init_forward_model_(self, init)

    def forward(self, feat: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        if feat.dim() != 2 or feat.shape[1] != self.feat_dim:
            raise ValueError(f"features must have shape [B, {self.feat_dim}], got {tuple(feat.shape)}")
        a = one_hot_actions(act, self.n_actions)
        x = self.drop(F.leaky_relu(self.inp(torch.cat([feat, a], dim=-1)), LEAKY_SLOPE))
        for first, second in self.blocks:
            res = self.drop(F.leaky_relu(first(torch.cat([x, a], dim=-1)), LEAKY_SLOPE))
            x = x + second(torch.cat([res, a], dim=-1))
        return self.out(torch.cat([x, a], dim=-1))


class DigitClassifier(nn.Module):
    """A small MNIST classifier: uint8 images [B, 28, 28] -> scaled to [0, 1] -> MLP -> class logits [B, 10]."""

    def __init__(self, hidden: int = 256, n_classes: int = 10, image_size: int = 28 * 28):
        super().__init__()
        self.net = nn.Sequential(nn.Flatten(), mlp(image_size, hidden, n_classes, n_hidden=2))
        self.n_classes = n_classes

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.net(images.float() / 255.0)


class ClassProbabilities(nn.Module):
    """The "classification features" of paper section 4 for MNIST: phi(x) = softmax(classifier(x))."""

    def __init__(self, classifier: nn.Module):
        super().__init__()
        self.classifier = classifier

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.classifier(images), dim=-1)


class Standardize(nn.Module):
    """(x - mean) / std with fixed statistics (buffers), e.g. from a random agent's observations."""

    def __init__(self, mean: torch.Tensor, std: torch.Tensor | float):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32).clone())
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32).clone().clamp_min(1e-6))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # x / std - mean / std in one fused pass over the batch; the cast comes first, since addcmul on uint8 pixels
        # takes a slow mixed-dtype path (the same numbers either way)
        return torch.addcmul(-self.mean / self.std, x.float(), 1 / self.std)


# (out_channels, kernel, stride) per conv layer
REFERENCE_CONV = ((32, 8, 4), (64, 4, 2), (64, 3, 1))  # the reference's 84x84 Atari CNN
SMALL_CONV = ((16, 3, 1), (32, 3, 2))  # the same idea for small images (the noisy-TV maze, 16x32)
DQN_2013_CONV = ((16, 8, 4), (32, 4, 2))  # Mnih et al. 2013's smaller 84x84 CNN: a third of the reference's work


def conv_spec_for(obs_shape: tuple[int, ...]) -> tuple[tuple[int, int, int], ...]:
    """The reference CNN for images of at least 84 pixels a side, the small one below that."""
    return REFERENCE_CONV if min(obs_shape[1:]) >= 84 else SMALL_CONV


class ConvTrunk(nn.Module):
    """Conv layers with leaky ReLU (slope 0.2), flattened, then one linear layer to `out_dim` (no activation).

    With REFERENCE_CONV and out_dim 512 this is the reference code's feature CNN. Input [B, C, H, W].
    """

    def __init__(self, obs_shape: tuple[int, int, int], out_dim: int, spec: tuple[tuple[int, int, int], ...] | None = None):
        super().__init__()
        if len(obs_shape) != 3:
            raise ValueError(f"ConvTrunk takes image observations [C, H, W], got shape {obs_shape}")
        layers: list[nn.Module] = []
        channels = obs_shape[0]
        for out_channels, kernel, stride in spec or conv_spec_for(obs_shape):
            layers += [nn.Conv2d(channels, out_channels, kernel, stride), nn.LeakyReLU(LEAKY_SLOPE)]
            channels = out_channels
        self.convs = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            flat = self.convs(torch.zeros(1, *obs_shape)).shape[1]
        self.linear = nn.Linear(flat, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        weight = self.convs[0].weight
        if weight.is_contiguous(memory_format=torch.channels_last) and not weight.is_contiguous():
            # after .to(memory_format=torch.channels_last): given an NCHW batch, mkldnn would convert it for the forward
            # pass and again for the backward pass; here once, the same values
            x = x.contiguous(memory_format=torch.channels_last)
        return self.linear(self.convs(x))


def normc_(weight: torch.Tensor, scale: float = 1.0) -> torch.Tensor:
    """The reference's `normc_initializer(scale)` for a dense kernel [out, in]: each output unit's weights a
    random direction of norm `scale`."""
    with torch.no_grad():
        weight.normal_()
        return weight.mul_(scale / weight.norm(dim=1, keepdim=True))


def reference_init_(module: nn.Module) -> nn.Module:
    """Initialise as the reference's TF1 layers do: Glorot-uniform conv kernels (`tf.layers.conv2d`), normc(1.0)
    dense kernels (large-scale-curiosity's `utils.fc`), zero biases.

    PyTorch's defaults (Kaiming-uniform, non-zero biases) give a fixed random CNN a constant part of the
    features, the same for every input, that dwarfs the part that tells inputs apart.
    """
    for layer in module.modules():
        if isinstance(layer, nn.Conv2d):
            nn.init.xavier_uniform_(layer.weight)
        elif isinstance(layer, nn.Linear):
            normc_(layer.weight)
        if isinstance(layer, (nn.Conv2d, nn.Linear)) and layer.bias is not None:
            nn.init.zeros_(layer.bias)
    return module


def random_feature_encoder(
    obs_shape: tuple[int, int, int], feat_dim: int, obs_mean: torch.Tensor, obs_std: torch.Tensor | float
) -> nn.Sequential:
    """Random features phi (Burda et al. 2019): standardised pixels -> a ConvTrunk initialised as the reference's
    TF1 code (`reference_init_`), no parameter taking a gradient. ICM switches them on to learn its own."""
    trunk = reference_init_(ConvTrunk(obs_shape, feat_dim))
    return nn.Sequential(Standardize(obs_mean, obs_std), trunk).requires_grad_(False)


def rotate(images: torch.Tensor, angles: torch.Tensor, padding_mode: str = "zeros") -> torch.Tensor:
    """Rotate each image [B, C, H, W] by its angle [B] (radians, anticlockwise on screen) about its centre;
    what comes in from outside the image is 0, or with padding_mode="border" the nearest edge pixel."""
    cos, sin = torch.cos(angles), torch.sin(angles)
    zero = torch.zeros_like(cos)
    # grid_sample maps output pixels to input pixels, so the matrix is the inverse rotation; y points down on screen
    theta = torch.stack([torch.stack([cos, -sin, zero], -1), torch.stack([sin, cos, zero], -1)], 1)
    grid = F.affine_grid(theta, list(images.shape), align_corners=False)
    return F.grid_sample(images, grid, mode="bilinear", padding_mode=padding_mode, align_corners=False)


class RotatedFCN(nn.Module):
    """Scores every pixel for a push and a grasp at each of R orientations (Zeng et al. 2018; paper section 5.3).

    Each of R rotated copies of the image goes through one fully convolutional net that gives `outputs`
    numbers for a push and for a grasp along +x at every pixel; rotating the maps back makes map r speak
    for the primitive at angle r * 2 pi / R from +x towards +y (clockwise on the image: the tabletop's
    convention, y down). Returns [B, 2 * R * H * W, outputs] in the env's flat action order
    ((primitive * R + r) * H + y) * W + x.
    """

    def __init__(self, obs_shape: tuple[int, int, int], rotations: int, width: int = 16, outputs: int = 1):
        super().__init__()
        self.obs_shape, self.rotations, self.outputs = tuple(obs_shape), rotations, outputs
        self.n_actions = 2 * rotations * obs_shape[1] * obs_shape[2]
        # the image's edge is padded with itself, on rotation and in every convolution, so that no pixel
        # near it looks new to the nets (with zeros, the corners drew the ensemble's disagreement: measured)
        same = dict(padding_mode="replicate")
        self.fcn = nn.Sequential(
            nn.Conv2d(obs_shape[0], width, 3, padding=1, **same),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=2, dilation=2, **same),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=1, **same),
            nn.ReLU(),
            nn.Conv2d(width, 2 * outputs, 1),
        )
        self.register_buffer("angles", torch.arange(rotations) * (2 * math.pi / rotations))
        # channels-last kernels and images, the same numbers up to rounding: faster on one thread, as every run of a
        # sweep has (the speed-ups, by size and thread count: benchmarks/results/rotated_fcn_layout.json)
        self.fcn.to(memory_format=torch.channels_last)

    def _maps(self, images: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
        """The FCN's maps [N, 2 * outputs, H, W] of each image turned by its angle, turned back."""
        turned = rotate(images, angles, "border").contiguous(memory_format=torch.channels_last)
        return rotate(self.fcn(turned), -angles).contiguous()

    def check(self, obs: torch.Tensor) -> None:
        if obs.dim() != 4 or tuple(obs.shape[1:]) != self.obs_shape:
            raise ValueError(
                f"observations must have shape [B, {', '.join(map(str, self.obs_shape))}], got {tuple(obs.shape)}"
            )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        self.check(obs)
        batch, R, (H, W) = obs.shape[0], self.rotations, obs.shape[2:]
        copies = obs.repeat_interleave(R, dim=0)  # [B * R, C, H, W], rotation fastest
        angles = self.angles.repeat(batch)
        # turning the image anticlockwise by angle r brings orientation r (clockwise from +x) onto +x
        maps = self._maps(copies, angles)  # [B * R, 2 * outputs, H, W]
        maps = maps.view(batch, R, 2, self.outputs, H, W).permute(0, 2, 1, 4, 5, 3)  # [B, 2, R, H, W, outputs]
        return maps.reshape(batch, -1, self.outputs)

    def at_actions(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """`forward(obs)` at one integer action per image, [B, outputs], from one rotated copy each: R times less work."""
        self.check(obs)
        if actions.dim() != 1 or actions.shape[0] != obs.shape[0]:
            raise ValueError(f"actions must have shape [{obs.shape[0]}], got {tuple(actions.shape)}")
        if actions.numel() and (actions.min() < 0 or actions.max() >= self.n_actions):
            raise ValueError(
                f"actions must lie in [0, {self.n_actions}), got values in [{int(actions.min())}, {int(actions.max())}]"
            )
        H, W = self.obs_shape[1:]
        channel, pixel = actions.long() // (H * W), actions.long() % (H * W)  # the flat order's (primitive * R + r, y * W + x)
        primitive, rotation, y, x = channel // self.rotations, channel % self.rotations, pixel // W, pixel % W
        angles = self.angles[rotation]
        maps = self._maps(obs, angles).view(obs.shape[0], 2, self.outputs, H, W)
        return maps[torch.arange(obs.shape[0]), primitive, :, y, x]


class RotatedFCNPolicy(RotatedFCN):
    """The tabletop policy: one logit per action, [B, 2 * R * H * W], from a `RotatedFCN`."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return super().forward(obs).squeeze(-1)


class ActionMapForwardNet(RotatedFCN):
    """Forward model of the tabletop (paper section 5.3): f(x, a), the outcome [D] that action a will have
    on image x, read from an outcome map that a `RotatedFCN` computes for every action at once.

    f(x, a) = sum_a' onehot(a)_a' F(x)_a', so a straight-through action [B, A] of floats selects its row
    and passes the gradient to the policy; `outcome_map` gives F(x), [B, A, D], for the disagreement of
    every action in one pass.
    """

    def outcome_map(self, obs: torch.Tensor) -> torch.Tensor:
        return super().forward(obs)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        if not act.is_floating_point():  # observed actions: only their own rotated copy is needed
            return self.at_actions(obs, act)
        return torch.einsum("ba,bad->bd", one_hot_actions(act, self.n_actions), self.outcome_map(obs))
