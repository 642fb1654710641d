"""The forward-model ensemble of paper section 3: K models f_theta_k(phi(s), a) -> phi(s').

Diversity comes from different initialisations and, as in the reference code, a fresh Bernoulli(keep)
mask on every member's per-sample loss at every minibatch (kept samples scaled by 1/keep). The K losses
are summed, not averaged. Members are looped over in Python, which on a 2-core CPU beats `torch.func.vmap`
over stacked members at the Atari sizes, where the time goes (`benchmarks/ensemble_layout.py` measures both).
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import nn

from minilib.nets import ResidualForwardNet


class ForwardEnsemble(nn.Module):
    """K forward models over shared inputs; `forward` returns predictions [K, B, D].

    The members are the reference's residual nets over features, initialised by `init` (`nets.FORWARD_INITS`; the
    authors' Glorot-uniform by default), or `member()` for other inputs (the tabletop's pixel-action model over images).
    """

    def __init__(
        self,
        k: int = 5,
        feat_dim: int = 512,
        n_actions: int = 1,
        hidden: int = 512,
        n_blocks: int = 4,
        keep_prob: float = 0.8,
        member: Callable[[], nn.Module] | None = None,
        init: str = "glorot",
    ):
        super().__init__()
        if k < 2:
            raise ValueError(f"an ensemble needs at least 2 members to disagree, got k={k}")
        if not 0.0 < keep_prob <= 1.0:
            raise ValueError(f"keep_prob must lie in (0, 1], got {keep_prob}")
        self.k, self.feat_dim, self.n_actions, self.keep_prob = k, feat_dim, n_actions, keep_prob
        build = member or (lambda: ResidualForwardNet(feat_dim, n_actions, hidden, n_blocks, init=init))
        self.members = nn.ModuleList(build() for _ in range(k))

    def forward(self, feat: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return torch.stack([member(feat, act) for member in self.members])

    def masks(self, batch_size: int, device: torch.device | None = None) -> torch.Tensor:
        """A fresh Bernoulli(keep_prob) mask per member and sample, scaled by 1/keep_prob: [K, B]."""
        keep = torch.rand(self.k, batch_size, device=device) < self.keep_prob
        return keep.float() / self.keep_prob

    def member_losses(self, feat: torch.Tensor, act: torch.Tensor, next_feat: torch.Tensor) -> torch.Tensor:
        """Each member's masked mean squared error [K]: mean over dims per sample, masked, mean over samples."""
        preds = self(feat, act)
        if next_feat.shape != preds.shape[1:]:
            raise ValueError(f"next features must have shape {tuple(preds.shape[1:])}, got {tuple(next_feat.shape)}")
        per_sample = ((preds - next_feat.detach().unsqueeze(0)) ** 2).mean(dim=-1)
        return (self.masks(feat.shape[0], feat.device) * per_sample).mean(dim=1)

    def loss(self, feat: torch.Tensor, act: torch.Tensor, next_feat: torch.Tensor) -> torch.Tensor:
        """The training loss: the members' masked losses summed (as the reference code does)."""
        return self.member_losses(feat, act, next_feat).sum()
