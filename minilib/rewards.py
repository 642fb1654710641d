"""Intrinsic rewards behind one interface: `reward(obs, act, next_obs) -> [B]`, `update(...) -> dict`.

Each reward owns its forward model(s) and its Adam optimiser. With Adam, a separate optimiser with the
same learning rate takes the same steps as adding the reward's loss to the policy loss, as the reference
code does, because the two losses share no parameters.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import nn

from minilib.ensemble import ForwardEnsemble
from minilib.nets import ResidualForwardNet


def disagreement(preds: torch.Tensor) -> torch.Tensor:
    """Paper eq. 1: the population variance over the K members, averaged over the D feature dims.

    `preds` is [K, B, D]; returns [B]. Population (ddof 0, `unbiased=False`) as in the reference code.
    """
    if preds.dim() != 3:
        raise ValueError(f"preds must have shape [K, B, D] (members, batch, features), got {tuple(preds.shape)}")
    if preds.shape[0] < 2:
        raise ValueError(f"disagreement needs at least 2 members, got K={preds.shape[0]}")
    return preds.var(dim=0, unbiased=False).mean(dim=-1)


def prediction_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Curiosity as prediction error: the squared error of one forward model, averaged over dims: [B]."""
    if pred.shape != target.shape or pred.dim() != 2:
        raise ValueError(f"pred and target must both be [B, D], got {tuple(pred.shape)} and {tuple(target.shape)}")
    return ((pred - target) ** 2).mean(dim=-1)


class IntrinsicReward(nn.Module):
    """Shared machinery: a frozen feature encoder phi, tensor conversion and one Adam step per update."""

    def __init__(self, encoder: nn.Module, feat_dim: int, n_actions: int, lr: float, device: str | torch.device = "cpu"):
        super().__init__()
        self.encoder = encoder.requires_grad_(False).eval()
        self.feat_dim, self.n_actions, self.lr = feat_dim, n_actions, lr
        self.device = torch.device(device)

    def _build_optimiser(self, model: nn.Module) -> None:
        self.to(self.device)
        self.optimiser = torch.optim.Adam(model.parameters(), lr=self.lr)

    def features(self, obs) -> torch.Tensor:
        """phi(obs) with the encoder frozen: [B, feat_dim]."""
        with torch.no_grad():
            feat = self.encoder(torch.as_tensor(np.asarray(obs) if not torch.is_tensor(obs) else obs, device=self.device))
        if feat.dim() != 2 or feat.shape[1] != self.feat_dim:
            raise ValueError(f"the encoder must return features [B, {self.feat_dim}], got {tuple(feat.shape)}")
        return feat

    def actions(self, act) -> torch.Tensor:
        return torch.as_tensor(act, device=self.device)

    def _step(self, loss: torch.Tensor, name: str) -> dict[str, float]:
        if not torch.isfinite(loss):
            raise FloatingPointError(f"{type(self).__name__}: the {name} is {loss.item()}; lower the learning rate or check the inputs")
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        self.optimiser.step()
        return {name: loss.item()}


class DisagreementReward(IntrinsicReward):
    """Paper eq. 1 on a ForwardEnsemble: r = Var_k f_k(phi(s), a). Does not use s'."""

    def __init__(self, encoder: nn.Module, feat_dim: int, n_actions: int, k: int = 5, hidden: int = 512,
                 n_blocks: int = 4, keep_prob: float = 0.8, lr: float = 1e-4, device: str | torch.device = "cpu"):
        super().__init__(encoder, feat_dim, n_actions, lr, device)
        self.ensemble = ForwardEnsemble(k, feat_dim, n_actions, hidden, n_blocks, keep_prob)
        self._build_optimiser(self.ensemble)

    def reward(self, obs, act, next_obs=None) -> torch.Tensor:
        with torch.no_grad():
            return disagreement(self.ensemble(self.features(obs), self.actions(act)))

    def update(self, obs, act, next_obs) -> dict[str, float]:
        return self._step(self.ensemble.loss(self.features(obs), self.actions(act), self.features(next_obs)), "forward_loss")


class PredictionErrorReward(IntrinsicReward):
    """Curiosity on fixed features (Burda et al. 2019): r = ||f(phi(s), a) - phi(s')||^2 / D."""

    def __init__(self, encoder: nn.Module, feat_dim: int, n_actions: int, hidden: int = 512, n_blocks: int = 4,
                 lr: float = 1e-4, device: str | torch.device = "cpu"):
        super().__init__(encoder, feat_dim, n_actions, lr, device)
        self.forward_model = ResidualForwardNet(feat_dim, n_actions, hidden, n_blocks)
        self._build_optimiser(self.forward_model)

    def _errors(self, obs, act, next_obs) -> torch.Tensor:
        return prediction_error(self.forward_model(self.features(obs), self.actions(act)), self.features(next_obs))

    def reward(self, obs, act, next_obs) -> torch.Tensor:
        with torch.no_grad():
            return self._errors(obs, act, next_obs)

    def update(self, obs, act, next_obs) -> dict[str, float]:
        return self._step(self._errors(obs, act, next_obs).mean(), "forward_loss")


REWARDS: dict[str, Callable[..., IntrinsicReward]] = {
    "disagreement": DisagreementReward,
    "prediction_error": PredictionErrorReward,
}


def make(name: str, **kwargs) -> IntrinsicReward:
    """Build an intrinsic reward by name; an unknown name raises a ValueError listing the known ones."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}: choose one of {', '.join(sorted(REWARDS))}")
    return REWARDS[name](**kwargs)
