"""Tabletop explorers (paper section 5.3): ways to choose actions and learn from their outcomes.

`DifferentiableDisagreement` is eq. 2's alternation (a model step on observed transitions, then policy steps
through the frozen ensemble, with an objective of `minilib.differentiable`); `Reinforce` is the baseline, the
same policy trained by REINFORCE on one scalar reward per sample; `RandomExplorer` is the floor. They share a
replay buffer of uint8 images and an outcome that their forward models predict: `image_change`, or
`RandomFeatureChange`, fixed random CNN features of the (noisy) camera images.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from minilib.differentiable import disagreement_map, expected_disagreement, outcome_maps, straight_through_disagreement
from minilib.ensemble import ForwardEnsemble
from minilib.nets import random_feature_encoder
from minilib.normalize import RunningMeanStd
from minilib.rewards import disagreement, prediction_error


class ForwardModel(nn.Module):
    """One forward model with the ensemble's interface (predictions [1, B, D], a loss): curiosity's model."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, inputs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(inputs, act).unsqueeze(0)

    def loss(self, inputs: torch.Tensor, act: torch.Tensor, next_feat: torch.Tensor) -> torch.Tensor:
        return prediction_error(self.net(inputs, act), next_feat.detach()).mean()


def image_change(obs: np.ndarray, next_obs: np.ndarray, scale: float = 256.0) -> torch.Tensor:
    """What a tabletop action did, [B, 2C]: per channel of the uint8 images, the mean absolute and the mean
    signed change, times `scale` (a 1/64 of the image changed from black to white reads 1).

    It is the same wherever on the table the action acts, as the fully convolutional models are; it is 0
    exactly for an action that touched nothing, and it differs between objects, primitives and angles.
    """
    change = (torch.as_tensor(next_obs).float() - torch.as_tensor(obs).float()) / 255.0
    return scale * torch.cat([change.abs().mean(dim=(2, 3)), change.mean(dim=(2, 3))], dim=1)


class RandomFeatureChange:
    """What a tabletop action did as fixed random CNN features: phi(x') - phi(x), [B, D], with phi the
    random feature encoder of the Atari experiments (`nets.random_feature_encoder`: per-channel standardised
    pixels, the small conv trunk, the reference's init, no gradient).

    The paper's outcome is an embedding of the next camera image, phi(x'). Predicting the change instead is
    the same forward model written residually, f(x, a) = phi(x) + g(x, a): the fully convolutional models
    see a patch around each action, not the whole image whose embedding phi(x) is, so phi(x) is added outside
    them. Prediction error ||phi(x) + g - phi(x')||^2 and disagreement Var_k(phi(x) + g_k) are the same either
    way. Unlike `image_change`, it is not 0 for an action that touched nothing where the camera is noisy.
    """

    def __init__(self, images: np.ndarray, feat_dim: int, seed: int):
        """`images`: uint8 [N, C, H, W] whose per-channel mean and std standardise the pixels (the run's
        first tables); the encoder's weights come from `seed`."""
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            pixels = torch.as_tensor(images).float()
            mean, std = pixels.mean(dim=(0, 2, 3))[:, None, None], pixels.std(dim=(0, 2, 3))[:, None, None]
            self.encoder = random_feature_encoder(tuple(images.shape[1:]), feat_dim, mean, std)

    def __call__(self, obs: np.ndarray, next_obs: np.ndarray) -> torch.Tensor:
        with torch.no_grad():
            return self.encoder(torch.as_tensor(next_obs)) - self.encoder(torch.as_tensor(obs))


class ReplayBuffer:
    """The transitions seen so far (uint8 images), sampled uniformly for the models' and the policy's steps."""

    def __init__(self, obs_shape: tuple[int, ...], capacity: int):
        self.obs = np.zeros((capacity, *obs_shape), dtype=np.uint8)
        self.next_obs = np.zeros_like(self.obs)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.capacity, self.size, self.cursor, self.last_added = capacity, 0, 0, 0

    def add(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray) -> None:
        self.last_added = len(obs)
        for o, a, n in zip(obs, actions, next_obs):
            self.obs[self.cursor], self.actions[self.cursor], self.next_obs[self.cursor] = o, a, n
            self.cursor = (self.cursor + 1) % self.capacity
            self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator, with_latest: bool = False) -> np.ndarray:
        """Indices of a minibatch drawn uniformly, after those of the last `add` if `with_latest`."""
        newest = (self.cursor - 1 - np.arange(min(self.last_added, batch_size) if with_latest else 0)) % self.capacity
        return np.concatenate([newest, rng.integers(self.size, size=batch_size - len(newest))])


def sample_actions(policy: nn.Module, obs: np.ndarray, generator: torch.Generator | None = None) -> np.ndarray:
    """Flat actions [B] sampled from the policy's softmax on uint8 observations [B, C, H, W]."""
    with torch.no_grad():
        logits = policy(ModelExplorer.scaled(obs))
    return torch.multinomial(F.softmax(logits, dim=-1), 1, generator=generator).squeeze(-1).numpy()


class Explorer:
    """A way to choose tabletop actions and to learn from their outcomes: `act`, then `learn` on the result."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Flat actions [B] for uint8 observations [B, C, H, W]."""
        raise NotImplementedError

    def learn(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray) -> dict[str, float]:
        """Learn from the latest transitions; returns the logged numbers."""
        return {}


class RandomExplorer(Explorer):
    """Uniformly random actions: the floor every method should rise above."""

    def __init__(self, n_actions: int, seed: int = 0):
        self.n_actions, self.rng = n_actions, np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.integers(self.n_actions, size=len(obs))


def normalised_entropy(logits: torch.Tensor) -> torch.Tensor:
    """The policy's entropy in units of its maximum, log A, averaged over states: 1 for uniform actions."""
    return -(F.softmax(logits, -1) * F.log_softmax(logits, -1)).sum(-1).mean() / np.log(logits.shape[-1])


class ModelExplorer(Explorer):
    """The parts shared by the learning explorers: a policy, forward models f(x, a) of what an action does
    (`outcome(x, x')`, e.g. `image_change`), a replay buffer, the models' step, and the policy's step with
    the entropy bonus that every method gets alike."""

    def __init__(
        self,
        policy: nn.Module,
        models: ForwardEnsemble | ForwardModel,
        outcome: Callable[[np.ndarray, np.ndarray], torch.Tensor],
        lr_policy: float,
        lr_model: float,
        batch_size: int = 32,
        model_steps: int = 1,
        policy_steps: int = 1,
        entropy_coef: float = 0.0,
        capacity: int = 100_000,
        seed: int = 0,
    ):
        if model_steps < 1 or policy_steps < 1:
            raise ValueError(f"model_steps and policy_steps must be at least 1, got {model_steps} and {policy_steps}")
        self.policy, self.models, self.outcome = policy, models, outcome
        self.model_steps, self.policy_steps, self.entropy_coef = model_steps, policy_steps, entropy_coef
        self.policy_optimiser = torch.optim.Adam(policy.parameters(), lr=lr_policy)
        self.model_optimiser = torch.optim.Adam(models.parameters(), lr=lr_model)
        self.buffer = ReplayBuffer(policy.obs_shape, capacity)
        self.batch_size, self.rng = batch_size, np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)

    @staticmethod
    def scaled(obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """uint8 images to floats in [0, 1], the input of the policy and of the forward models."""
        return torch.as_tensor(obs).float() / 255.0

    def act(self, obs: np.ndarray) -> np.ndarray:
        return sample_actions(self.policy, obs, self.generator)

    def model_step(self) -> float:
        """Eq. 2's first line, `model_steps` times on minibatches of the buffer: the members' masked squared
        errors, summed; returns the last loss."""
        for _ in range(self.model_steps):
            # the newest transitions in every minibatch: where the policy has just gone is learnt at once
            index = self.buffer.sample(self.batch_size, self.rng, with_latest=True)
            outcome = self.outcome(self.buffer.obs[index], self.buffer.next_obs[index])
            loss = self.models.loss(self.scaled(self.buffer.obs[index]), torch.as_tensor(self.buffer.actions[index]), outcome)
            _step(self.model_optimiser, loss, "forward-model loss")
        return loss.item()

    def policy_update(self, loss: torch.Tensor, logits: torch.Tensor, name: str) -> None:
        """One Adam step of the policy on `loss` minus the entropy bonus (in units of its maximum), which keeps
        a policy from settling on one action before the models know it."""
        _step(self.policy_optimiser, loss - self.entropy_coef * normalised_entropy(logits), name)


class DifferentiableDisagreement(ModelExplorer):
    """Paper eq. 2: the policy ascends the ensemble's disagreement on its own actions, the ensemble frozen.

    The members score every action in one pass (`ActionMapForwardNet`). With an integer `policy_samples` S
    the objective is the paper's straight-through estimate from S sampled actions per state
    (`straight_through_disagreement`); with None it is `expected_disagreement` over every action, exact, which
    the paper does not use (it needs the disagreement of every action, which the action-map models give). The
    policy takes `policy_steps` steps after each model step: they ask the frozen models about states
    already seen, so they need no new sample.
    """

    def __init__(self, *args, policy_batch: int = 8, policy_samples: int | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        if policy_samples is not None and policy_samples < 1:
            raise ValueError(f"policy_samples must be None (the exact expectation) or at least 1, got {policy_samples}")
        self.policy_batch, self.policy_samples = policy_batch, policy_samples
        # draws the straight-through actions, logits [B, A] -> one-hot [B, A]; None: `nets.straight_through` from
        # the explorer's generator (notebook 04 puts the learner's own here)
        self.straight_through: Callable[[torch.Tensor], torch.Tensor] | None = None

    def objective(self, obs: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
        """The mean disagreement of the policy's actions on these states, differentiable in the logits."""
        maps = outcome_maps(self.models, obs)
        if self.policy_samples is None:
            return expected_disagreement(disagreement_map(maps), logits).mean()
        return straight_through_disagreement(maps, logits, self.policy_samples, self.generator, self.straight_through).mean()

    def policy_step(self) -> float:
        """Eq. 2's second line on `policy_batch` states of the buffer: each state's gradient speaks for every
        action at once, so a few states make a step, and no new sample is needed."""
        obs = self.scaled(self.buffer.obs[self.buffer.sample(self.policy_batch, self.rng)])
        logits = self.policy(obs)
        objective = self.objective(obs, logits)
        # ascend log(mean disagreement), not eq. 2's disagreement itself: the same direction, free of the
        # disagreement's scale, which falls by orders of magnitude as the models learn and would otherwise sink
        # below Adam's epsilon
        self.policy_update(-torch.log(objective + 1e-12), logits, "disagreement of the policy's actions")
        return objective.item()

    def learn(self, obs, actions, next_obs) -> dict[str, float]:
        self.buffer.add(obs, actions, next_obs)
        model_loss = self.model_step()
        for _ in range(self.policy_steps):
            policy_disagreement = self.policy_step()
        return {"model_loss": model_loss, "policy_disagreement": policy_disagreement}


class Reinforce(ModelExplorer):
    """The baseline: the same policy trained by REINFORCE on one scalar intrinsic reward per sample,
    prediction error (curiosity, the paper's baseline, with a `ForwardModel`) or disagreement (an ensemble).

    Each sample is a one-step episode whose return is r. With `baseline="mean_std"` the policy's loss is
    -(r - mean) / std * log pi(a | x) over the latest transitions, the running mean and std of r its baseline
    and scale; with `baseline="mean"` it is -(r - mean) * log pi(a | x), the running mean alone (the plain
    REINFORCE of Williams 1992 that the paper's text names). r is computed before the models learn from
    those transitions. REINFORCE's gradient is an expectation under the policy that drew the samples:
    `policy_steps` > 1 reuses them after the policy has moved, which the gradient does not license but which
    may still pay (the tabletop experiment tunes the number of steps for every method alike).
    """

    OUTCOME_REWARDS = ("prediction_error", "disagreement")
    BASELINES = ("mean_std", "mean")

    def __init__(self, *args, reward: str = "prediction_error", baseline: str = "mean_std", **kwargs):
        super().__init__(*args, **kwargs)
        if reward not in self.OUTCOME_REWARDS:
            raise ValueError(f"unknown REINFORCE reward {reward!r}: choose one of {', '.join(self.OUTCOME_REWARDS)}")
        if baseline not in self.BASELINES:
            raise ValueError(f"unknown REINFORCE baseline {baseline!r}: choose one of {', '.join(self.BASELINES)}")
        needs = ForwardEnsemble if reward == "disagreement" else ForwardModel
        if not isinstance(self.models, needs):
            raise ValueError(f"REINFORCE on {reward} takes its models as a {needs.__name__}, got {type(self.models).__name__}")
        self.reward, self.baseline = reward, baseline
        self.reward_stats = RunningMeanStd(shape=())

    def intrinsic_reward(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray) -> torch.Tensor:
        with torch.no_grad():
            preds = self.models(self.scaled(obs), torch.as_tensor(actions))
            if self.reward == "disagreement":
                return disagreement(preds)
            return prediction_error(preds[0], self.outcome(obs, next_obs))

    def advantage(self, reward: torch.Tensor) -> torch.Tensor:
        """Each one-step episode's return less the running mean of the returns so far (these included), divided
        by their running std where the baseline is "mean_std"."""
        self.reward_stats.update(reward.numpy())
        advantage = reward - float(self.reward_stats.mean)
        if self.baseline == "mean_std":
            advantage = advantage / (float(np.sqrt(self.reward_stats.var)) + 1e-8)
        return advantage

    def learn(self, obs, actions, next_obs) -> dict[str, float]:
        reward = self.intrinsic_reward(obs, actions, next_obs)
        advantage = self.advantage(reward)
        for _ in range(self.policy_steps):
            logits = self.policy(self.scaled(obs))
            log_prob = F.log_softmax(logits, dim=-1).gather(-1, torch.as_tensor(actions)[:, None]).squeeze(-1)
            self.policy_update(-(advantage * log_prob).mean(), logits, "REINFORCE loss")
        self.buffer.add(obs, actions, next_obs)
        return {"model_loss": self.model_step(), "intrinsic_reward": reward.mean().item()}


def _step(optimiser: torch.optim.Optimizer, loss: torch.Tensor, name: str) -> None:
    if not torch.isfinite(loss):
        raise FloatingPointError(f"the {name} is {loss.item()}")
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    optimiser.step()
