"""Intrinsic rewards behind one interface: `reward(obs, act, next_obs) -> [B]`, `update(...) -> dict`.

The five of the paper's comparisons: `disagreement` (eq. 1), `prediction_error` (Burda et al. 2019),
`icm` (Pathak et al. 2017), `pred_error_variance` (section 3's ablation) and `dropout_disagreement`
(the "Bayesian" baseline, Gal and Ghahramani).

Each reward owns its forward model(s) and its Adam optimiser. With Adam, a separate optimiser with the
same learning rate takes the same steps as adding the reward's loss to the policy loss, as the reference
code does, because the two losses share no parameters. The forward models' dense layers (and ICM's inverse
head) start as the authors' `tf.layers.dense`: Glorot-uniform kernels, zero biases (`init`, `nets.FORWARD_INITS`).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np
import torch
from torch import nn

from minilib.ensemble import ForwardEnsemble
from minilib.nets import ResidualForwardNet, frozen, init_forward_model_, mlp, random_feature_encoder


def disagreement(preds: torch.Tensor) -> torch.Tensor:
    """Paper eq. 1: the population variance over the K members, averaged over the D feature dims.

    `preds` is [K, B, D]; returns [B]. Population (ddof 0, `unbiased=False`) as in the reference code.
    """
    if preds.dim() != 3:
        raise ValueError(f"preds must have shape [K, B, D] (members, batch, features), got {tuple(preds.shape)}")
    if preds.shape[0] < 2:
        raise ValueError(f"disagreement needs at least 2 members, got K={preds.shape[0]}")
    # written out, as deviations from the first member: exactly 0 when all agree (torch.var's rounding is not)
    deviations = preds - preds[0]
    return ((deviations - deviations.mean(dim=0)) ** 2).mean(dim=0).mean(dim=-1)


def prediction_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Curiosity as prediction error: the squared error of one forward model, averaged over dims: [B]."""
    if pred.shape != target.shape or pred.dim() != 2:
        raise ValueError(f"pred and target must both be [B, D], got {tuple(pred.shape)} and {tuple(target.shape)}")
    return ((pred.float() - target.float()) ** 2).mean(dim=-1)  # in fp32 under bf16 autocast too


class IntrinsicReward(nn.Module):
    """Shared machinery: the feature encoder phi (frozen unless the reward learns it), tensor conversion,
    and one Adam step per update that stops, naming the quantity, on a NaN.

    Each reward is defined on features, in `reward_from_features` and `update_from_features`; `reward` and
    `update` encode observations first. With a fixed encoder the features of a rollout can be computed
    once and reused for every minibatch (PPOTrainer does); ICM, which learns its encoder, cannot.
    """

    uses_next_state = True  # False for the rewards that look at (s, a) only
    learns_features = False  # True for ICM

    def __init__(self, encoder: nn.Module, feat_dim: int, n_actions: int, lr: float, device: str | torch.device = "cpu"):
        super().__init__()
        # a learning reward (ICM) trains every parameter of the encoder it is given, even one built frozen
        # (`nets.random_feature_encoder`); the others freeze it
        self.encoder = encoder.requires_grad_(self.learns_features).train(self.learns_features)
        self.feat_dim, self.n_actions, self.lr = feat_dim, n_actions, lr
        self.device = torch.device(device)

    def _build_optimiser(self, *models: nn.Module) -> None:
        self.to(self.device)
        self.optimiser = torch.optim.Adam(
            [p for m in models for p in m.parameters()], lr=self.lr, fused=True
        )  # one kernel for all tensors

    def _encode(self, obs) -> torch.Tensor:
        feat = self.encoder(torch.as_tensor(obs if torch.is_tensor(obs) else np.asarray(obs), device=self.device))
        if feat.dim() != 2 or feat.shape[1] != self.feat_dim:
            raise ValueError(f"the encoder must return features [B, {self.feat_dim}], got {tuple(feat.shape)}")
        return feat

    def features(self, obs) -> torch.Tensor:
        """phi(obs) without a gradient: [B, feat_dim]."""
        with torch.no_grad():
            return self._encode(obs)

    def actions(self, act) -> torch.Tensor:
        return torch.as_tensor(act, device=self.device)

    def reward(self, obs, act, next_obs=None) -> torch.Tensor:
        """The intrinsic reward of each transition: [B]."""
        if self.uses_next_state and next_obs is None:
            raise ValueError(f"{type(self).__name__} needs next_obs: its reward depends on s'")
        next_feat = self.features(next_obs) if self.uses_next_state else None
        return self.reward_from_features(self.features(obs), act, next_feat)

    def update(self, obs, act, next_obs) -> dict[str, float]:
        """One Adam step on a minibatch of transitions; returns the losses."""
        return self.update_from_features(self.features(obs), act, self.features(next_obs))

    def reward_from_features(self, feat: torch.Tensor, act, next_feat: torch.Tensor | None) -> torch.Tensor:
        raise NotImplementedError(f"{type(self).__name__} defines no reward")

    def update_from_features(self, feat: torch.Tensor, act, next_feat: torch.Tensor) -> dict[str, float]:
        raise NotImplementedError(f"{type(self).__name__} learns its features: call update(obs, act, next_obs)")

    def _step(self, total: torch.Tensor, **losses: torch.Tensor) -> dict[str, float]:
        for name, value in losses.items():
            if not torch.isfinite(value):
                raise FloatingPointError(f"{type(self).__name__}: the {name} is {value.item()}")
        self.optimiser.zero_grad(set_to_none=True)
        with torch.autocast(self.device.type, enabled=False):  # a bf16 forward pass (PPOConfig.bf16) still steps in fp32
            total.backward()
            self.optimiser.step()
        return {name: value.item() for name, value in losses.items()}


class DisagreementReward(IntrinsicReward):
    """Paper eq. 1 on a ForwardEnsemble: r = Var_k f_k(phi(s), a). Does not use s'."""

    uses_next_state = False

    def __init__(
        self,
        encoder: nn.Module,
        feat_dim: int,
        n_actions: int,
        k: int = 5,
        hidden: int = 512,
        n_blocks: int = 4,
        keep_prob: float = 0.8,
        lr: float = 1e-4,
        device: str | torch.device = "cpu",
        init: str = "glorot",
        eq1: Callable[[torch.Tensor], torch.Tensor] = disagreement,
    ):
        super().__init__(encoder, feat_dim, n_actions, lr, device)
        self.ensemble = ForwardEnsemble(k, feat_dim, n_actions, hidden, n_blocks, keep_prob, init=init)
        self._build_optimiser(self.ensemble)
        self.eq1 = eq1  # the members' predictions [K, B, D] -> [B]; notebook 01 measures with the learner's own

    def reward_from_features(self, feat, act, next_feat=None) -> torch.Tensor:
        with torch.no_grad():
            return self.eq1(self.ensemble(feat, self.actions(act)))

    def differentiable_reward(self, feat: torch.Tensor, soft_actions: torch.Tensor) -> torch.Tensor:
        """Eq. 1 for float actions [B, n_actions] (a straight-through sample), differentiable in the actions
        and with no gradient into the frozen ensemble (paper section 3.3)."""
        with frozen(self.ensemble):
            return disagreement(self.ensemble(feat, soft_actions))

    def update_from_features(self, feat, act, next_feat) -> dict[str, float]:
        loss = self.ensemble.loss(feat, self.actions(act), next_feat)
        return self._step(loss, forward_loss=loss)


class PredErrorVarianceReward(DisagreementReward):
    """The ablation of paper section 3: the variance over members of each member's prediction error.

    Unlike eq. 1 it needs s', and it is zero whenever the members err by the same amount, even if they
    predict different things.
    """

    uses_next_state = True

    def reward_from_features(self, feat, act, next_feat) -> torch.Tensor:
        with torch.no_grad():
            errors = ((self.ensemble(feat, self.actions(act)) - next_feat.unsqueeze(0)) ** 2).mean(dim=-1)
            return errors.var(dim=0, unbiased=False)


class PredictionErrorReward(IntrinsicReward):
    """Curiosity on fixed features (Burda et al. 2019): r = ||f(phi(s), a) - phi(s')||^2 / D."""

    def __init__(
        self,
        encoder: nn.Module,
        feat_dim: int,
        n_actions: int,
        hidden: int = 512,
        n_blocks: int = 4,
        lr: float = 1e-4,
        device: str | torch.device = "cpu",
        dropout: float = 0.0,
        init: str = "glorot",
    ):
        super().__init__(encoder, feat_dim, n_actions, lr, device)
        self.forward_model = ResidualForwardNet(feat_dim, n_actions, hidden, n_blocks, dropout, init)
        self._build_optimiser(self.forward_model)

    def reward_from_features(self, feat, act, next_feat) -> torch.Tensor:
        with torch.no_grad():
            return prediction_error(self.forward_model(feat, self.actions(act)), next_feat)

    def update_from_features(self, feat, act, next_feat) -> dict[str, float]:
        loss = prediction_error(self.forward_model(feat, self.actions(act)), next_feat).mean()
        return self._step(loss, forward_loss=loss)


class DropoutDisagreementReward(PredictionErrorReward):
    """The "Bayesian disagreement" baseline: one forward model with dropout; eq. 1 over `n_samples`
    dropout masks (Monte-Carlo dropout, Gal and Ghahramani 2016) instead of over ensemble members."""

    uses_next_state = False

    def __init__(
        self,
        encoder: nn.Module,
        feat_dim: int,
        n_actions: int,
        hidden: int = 512,
        n_blocks: int = 4,
        dropout: float = 0.1,
        n_samples: int = 5,
        lr: float = 1e-4,
        device: str | torch.device = "cpu",
        init: str = "glorot",
    ):
        if not 0.0 < dropout < 1.0:
            raise ValueError(f"dropout must lie strictly between 0 and 1 for dropout disagreement, got {dropout}")
        super().__init__(encoder, feat_dim, n_actions, hidden, n_blocks, lr, device, dropout, init)
        self.n_samples = n_samples

    def reward_from_features(self, feat, act, next_feat=None) -> torch.Tensor:
        a = self.actions(act)
        with torch.no_grad():
            return disagreement(torch.stack([self.forward_model(feat, a) for _ in range(self.n_samples)]))


class ICMReward(IntrinsicReward):
    """Pathak et al. 2017: features learned by an inverse model a = g(phi(s), phi(s')); reward = forward error.

    Loss (1 - beta) * inverse cross-entropy + beta * forward error; the features learn from the inverse
    loss only (the forward model sees them detached), so they keep what the agent's actions control.
    """

    learns_features = True

    def __init__(
        self,
        encoder: nn.Module,
        feat_dim: int,
        n_actions: int,
        hidden: int = 512,
        n_blocks: int = 4,
        inverse_hidden: int = 256,
        beta: float = 0.2,
        lr: float = 1e-4,
        device: str | torch.device = "cpu",
        init: str = "glorot",
    ):
        super().__init__(encoder, feat_dim, n_actions, lr, device)
        self.beta = beta
        self.forward_model = ResidualForwardNet(feat_dim, n_actions, hidden, n_blocks, init=init)
        self.inverse_model = init_forward_model_(mlp(2 * feat_dim, inverse_hidden, n_actions, n_hidden=1), init)
        self._build_optimiser(self.encoder, self.forward_model, self.inverse_model)

    def reward_from_features(self, feat, act, next_feat) -> torch.Tensor:
        with torch.no_grad():
            return prediction_error(self.forward_model(feat, self.actions(act)), next_feat)

    def losses(self, obs, act, next_obs) -> dict[str, torch.Tensor]:
        """The inverse loss (cross-entropy of the action, through the encoder) and the forward loss (on
        detached features: the forward model's gradient never reaches the encoder)."""
        feat, next_feat, a = self._encode(obs), self._encode(next_obs), self.actions(act)
        inverse_loss = nn.functional.cross_entropy(self.inverse_model(torch.cat([feat, next_feat], dim=-1)), a.long())
        forward_loss = prediction_error(self.forward_model(feat.detach(), a), next_feat.detach()).mean()
        return {"forward_loss": forward_loss, "inverse_loss": inverse_loss}

    def update(self, obs, act, next_obs) -> dict[str, float]:
        losses = self.losses(obs, act, next_obs)
        total = (1 - self.beta) * losses["inverse_loss"] + self.beta * losses["forward_loss"]
        return self._step(total, **losses)


REWARDS: dict[str, Callable[..., IntrinsicReward]] = {
    "disagreement": DisagreementReward,
    "prediction_error": PredictionErrorReward,
    "icm": ICMReward,
    "pred_error_variance": PredErrorVarianceReward,
    "dropout_disagreement": DropoutDisagreementReward,
}


def make(name: str, **kwargs) -> IntrinsicReward:
    """Build an intrinsic reward by name; an unknown name raises a ValueError listing the known ones."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}: choose one of {', '.join(sorted(REWARDS))}")
    return REWARDS[name](**kwargs)


ENSEMBLE_REWARDS = ("disagreement", "pred_error_variance")  # the rewards that take `k` members


def make_on_random_features(
    name: str,
    obs_shape: tuple[int, int, int],
    n_actions: int,
    obs_mean: np.ndarray,
    obs_std: float,
    feat_dim: int,
    k: int = 5,
    **kwargs,
) -> IntrinsicReward:
    """`make(name)` on random CNN features of the standardised image (navigation and Atari, paper section 4):
    `obs_mean` per pixel and the scalar `obs_std` of `normalize.observation_mean_std`, the CNN initialised as the
    reference's (`nets.random_feature_encoder`).

    ICM trains its copy of the CNN by its inverse loss; the others keep it fixed. `k` goes to the ensemble
    rewards only.
    """
    encoder = random_feature_encoder(obs_shape, feat_dim, torch.as_tensor(obs_mean), obs_std)
    if name in ENSEMBLE_REWARDS:
        kwargs["k"] = k
    return make(name, encoder=encoder, feat_dim=feat_dim, n_actions=n_actions, **kwargs)


# transitions encoded and scored at a time: a chunk's activations stay in the CPU's cache
ROLLOUT_CHUNK = 512


class RolloutFeatures(NamedTuple):
    """phi(s) and phi(s') of every transition of a rollout, [T * N, D]."""

    obs: torch.Tensor
    next_obs: torch.Tensor


def rollout_features(
    reward: IntrinsicReward, obs: np.ndarray, next_obs: np.ndarray, done: np.ndarray, chunk: int = ROLLOUT_CHUNK
) -> RolloutFeatures:
    """The features of a rollout [T, N, ...] of transitions (obs, next_obs; `done` where an episode ended), each
    observation encoded once: s'_t is s_{t+1} of the same env, so only the last step's s' and the final s' of
    ended episodes are new. With a fixed encoder they serve every minibatch of the update."""
    T, N = done.shape

    def encode(batch: np.ndarray) -> torch.Tensor:
        return torch.cat([reward.features(batch[i : i + chunk]) for i in range(0, len(batch), chunk)]).float()

    feat = encode(obs.reshape(T * N, *obs.shape[2:])).reshape(T, N, -1)
    next_feat = torch.cat([feat[1:], feat[-1:]])
    fresh = done.copy()
    fresh[-1] = True
    rows = np.nonzero(fresh)
    next_feat[rows] = encode(next_obs[rows])
    return RolloutFeatures(feat.reshape(T * N, -1), next_feat.reshape(T * N, -1))


def rollout_rewards(
    reward: IntrinsicReward, features: RolloutFeatures, actions: np.ndarray, chunk: int = ROLLOUT_CHUNK
) -> np.ndarray:
    """`reward`'s r_int of every transition from its features [T * N, D] and actions [T * N], in fp32: [T * N]."""
    return (
        torch.cat(
            [
                reward.reward_from_features(
                    features.obs[i : i + chunk], actions[i : i + chunk], features.next_obs[i : i + chunk]
                )
                for i in range(0, len(actions), chunk)
            ]
        )
        .cpu()
        .numpy()
    )
