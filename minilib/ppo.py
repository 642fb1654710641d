"""PPO (Schulman et al. 2017) driven by intrinsic reward, in the manner of CleanRL: one config, one flat loop.

The intrinsic return is non-episodic (the end of an episode does not end what the agent has yet to learn,
as in the reference code). With intrinsic reward alone (ext_coef = 0, the reference default) the agent has
one value head, V_int, as the reference's, so that the game's score reaches no parameter of the agent. With
ext_coef > 0 (the maze's goal) it has a second, V_ext, for the episodic extrinsic return, and the advantage
ext_coef * A_ext + int_coef * A_int is that of the total reward ext_coef * r_ext + int_coef * r_int with each
part discounted over its own horizon. The intrinsic reward is scaled by the running std of its
forward-filtered return (`normalize.IntrinsicRewardScaler`; `reward_norm` picks another of `normalize.REWARD_NORMS`),
and the reward module is trained on every minibatch of every rollout, alongside the policy, as the reference trains
it jointly with the PPO loss. With `differentiable_coef` > 0 the policy's loss also ascends the disagreement of its
own straight-through action (paper section 5.3 A, Enduro; `differentiable.balanced_disagreement_term`): the gradient
through the ensemble that PPO alone does not use.

What CleanRL's `ppo_atari.py` does and this PPO does not, each as the authors' code (openai/large-scale-curiosity's
`cppo_agent.py`, which the paper's code builds on) does not:
- no clipping of the gradient's norm (CleanRL: 0.5);
- no clipping of the value loss (CleanRL clips V's change like the policy's ratio): the value losses are plain MSE;
- no annealing of the learning rate (CleanRL anneals it linearly to 0): Adam at a constant rate;
- advantages normalised once over the whole rollout, not per minibatch.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from dataclasses import dataclass, fields, replace
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical
from tqdm.auto import tqdm

from minilib import budget, differentiable
from minilib.envs.vector import step_values
from minilib.memory import keep_freed_memory
from minilib.nets import ConvTrunk, Standardize, mlp
from minilib.normalize import REWARD_NORMS, observation_mean_std, reward_scaler
from minilib.rewards import IntrinsicReward, RolloutFeatures, rollout_features, rollout_rewards
from minilib.seeding import derived_seeds, seed_everything
from minilib.seeding import device as pick_device
from minilib.visits import StateVisits

# What the reward module is given as s' at the step where an episode ends: "final", the episode's real last
# observation; "reset", the next episode's first, as the authors' code does (its vector env resets in the step and
# its next features are the rollout's shifted by one), which makes a random reset a random outcome of that step.
EPISODE_END_TARGETS = ("final", "reset")
SCORING_REWARDS = ("as_scored", "flattened")  # r_int on the scoring transitions as the module gives it, or flattened
# the env's info key that marks a transition whose action sticky actions replaced (envs.minatar); where the env
# reports it, each row logs the intrinsic reward on marked and unmarked transitions apart
STICKY_MARK = "sticky_replaced"


@dataclass
class PPOConfig:
    """PPO's settings; the defaults are the authors' (`paper` budget).

    A field added here must default to what every committed run did: a run's manifest records only the PPO
    settings its experiment overrode (its config's `ppo`), so a new default would change what a resumed or
    repeated run does while its manifest still reads as the same settings."""

    total_steps: int = 100_000_000  # agent steps summed over all envs (the paper runs 1e8)
    n_envs: int = 128  # parallel environments
    n_steps: int = 128  # steps each env takes per rollout
    epochs: int = 3  # passes over each rollout
    n_minibatches: int = 8  # minibatches per pass
    lr: float = 1e-4  # Adam learning rate of the policy (the reward module has its own)
    gamma: float = 0.99  # discount of the extrinsic return, which is episodic
    gamma_int: float = 0.99  # discount of the intrinsic return (non-episodic) and of the reward's forward filter
    gae_lambda: float = 0.95  # GAE's lambda
    clip: float = 0.1  # PPO's probability-ratio clip
    ent_coef: float = 0.001  # entropy bonus
    vf_coef: float = 0.5  # weight of the (unclipped, MSE) value losses
    ext_coef: float = 0.0  # weight of the extrinsic reward (0: pure exploration, the reference default, one value head)
    int_coef: float = 1.0  # weight of the intrinsic reward
    differentiable_coef: float = (
        0.0  # weight of the differentiable disagreement term, in units of the surrogate's gradient (section 5.3 A; 0: off)
    )
    clip_ext_reward: bool = True  # clip r_ext to [-1, 1] as the reference does
    hidden: int = 512  # width of the policy's two fully connected layers
    conv: tuple | None = None  # the policy CNN's (channels, kernel, stride) layers; None: nets.conv_spec_for(obs)
    obs_norm_steps: int = 10_000  # random-agent steps that fix the observation mean and std
    seed: int = 0  # seeds torch, numpy and the environments
    device: str = "auto"  # where the networks run: auto, cpu or cuda
    channels_last: bool = True  # the policy CNN's tensors in NHWC layout (faster convolutions on the CPU; same numbers)
    bf16: bool = False  # the networks' passes under bfloat16 autocast, the reward in fp32 (fast with AMX, and on GPUs)
    episode_end_target: str = "final"  # s' where an episode ends, for the reward: one of EPISODE_END_TARGETS
    reward_norm: str = "running_std"  # how r_int is scaled before its GAE: the reference's (normalize.REWARD_NORMS)
    count_states: bool = False  # log the distinct states seen (visits.StateVisits; worth it where an obs is a state)
    scoring_reward: str = "as_scored"  # r_int on transitions that change the score: one of SCORING_REWARDS

    def __post_init__(self):
        if self.batch_size % self.n_minibatches:
            raise ValueError(f"n_envs * n_steps = {self.batch_size} must divide into n_minibatches = {self.n_minibatches}")
        if self.total_steps < self.batch_size:
            raise ValueError(
                f"total_steps = {self.total_steps} is less than one rollout of n_envs * n_steps = {self.batch_size}"
            )
        for name in ("n_envs", "n_steps", "epochs", "n_minibatches", "hidden"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.episode_end_target not in EPISODE_END_TARGETS:
            raise ValueError(
                f"unknown episode_end_target {self.episode_end_target!r}: choose one of {', '.join(EPISODE_END_TARGETS)}"
            )
        if self.reward_norm not in REWARD_NORMS:
            raise ValueError(f"unknown reward_norm {self.reward_norm!r}: choose one of {', '.join(REWARD_NORMS)}")
        if self.scoring_reward not in SCORING_REWARDS:
            raise ValueError(f"unknown scoring_reward {self.scoring_reward!r}: choose one of {', '.join(SCORING_REWARDS)}")

    @property
    def batch_size(self) -> int:
        return self.n_envs * self.n_steps

    @property
    def n_updates(self) -> int:
        """Whole rollouts, rounded up: a run is never shorter than asked."""
        return -(-self.total_steps // self.batch_size)

    @classmethod
    def for_budget(cls, name: str | None = None, **overrides) -> "PPOConfig":
        """The reference sizes at `paper`; fewer envs, a smaller policy and a shorter warm-up below it."""
        scaled = budget.pick(
            quick=dict(n_envs=8, n_steps=64, hidden=64, obs_norm_steps=512, lr=5e-4),
            course=dict(n_envs=16, n_steps=128, hidden=256, obs_norm_steps=2048, lr=3e-4),
            paper=dict(),
            budget=name,
        )
        return replace(cls(), **{**scaled, **overrides})


class ActorCritic(nn.Module):
    """The policy: standardised observation -> CNN (or MLP) -> 2 x fc ReLU -> action logits, V_ext, V_int.

    With `extrinsic_value=False` there is no V_ext head (`value_ext` is None, and so is the V_ext returned):
    nothing of the extrinsic reward can reach the shared body.
    """

    def __init__(
        self,
        obs_shape: tuple[int, ...],
        n_actions: int,
        hidden: int,
        obs_mean: torch.Tensor,
        obs_std: torch.Tensor | float,
        conv: tuple | None = None,
        extrinsic_value: bool = True,
    ):
        super().__init__()
        trunk = (
            ConvTrunk(obs_shape, hidden, conv)
            if len(obs_shape) == 3
            else mlp(int(np.prod(obs_shape)), hidden, hidden, n_hidden=1)
        )
        self.body = nn.Sequential(Standardize(obs_mean, obs_std), trunk, nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.logits, self.value_int = nn.Linear(hidden, n_actions), nn.Linear(hidden, 1)
        self.value_ext = nn.Linear(hidden, 1) if extrinsic_value else None

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        h = self.body(obs)
        value_ext = self.value_ext(h).squeeze(-1) if self.value_ext is not None else None
        return self.logits(h), value_ext, self.value_int(h).squeeze(-1)


RewardBuilder = Callable[..., IntrinsicReward]  # (obs_mean, obs_std, device=...) -> the reward module, on that device


@dataclass
class Rollout:
    """What the agent saw and did in one rollout: arrays [T, N, ...] (time first), or [T * N, ...] once
    `flattened()`. `next_obs` is the s' of every transition given to the reward module (where an episode ended,
    its final observation or the next one's first: `PPOConfig.episode_end_target`); `value_ext` is None without a
    V_ext head; `sticky` marks the transitions whose action sticky actions replaced, None where the env does not
    say."""

    obs: np.ndarray
    next_obs: np.ndarray
    action: np.ndarray
    logp: np.ndarray
    value_int: np.ndarray
    value_ext: np.ndarray | None
    reward_ext: np.ndarray
    done: np.ndarray
    sticky: np.ndarray | None
    episode_returns: np.ndarray  # the scores of the episodes that ended in the rollout

    def flattened(self) -> "Rollout":
        """The same transitions with time and env merged, [T * N, ...], for minibatches."""

        def flat(a):
            return None if a is None else a.reshape(-1, *a.shape[2:])

        return Rollout(
            *(flat(getattr(self, f.name)) for f in fields(self) if f.name != "episode_returns"), self.episode_returns
        )


@dataclass
class Targets:
    """What PPO's loss asks of a rollout, flat [T * N]: the normalised advantage and the value heads' returns."""

    advantage: np.ndarray
    return_int: np.ndarray
    return_ext: np.ndarray | None


class PPOTrainer:
    """PPO over a vector env (autoreset in the same step); `run_update()` collects one rollout and learns from it.

    `reward_builder(obs_mean, obs_std, device=...)` builds the intrinsic reward on the trainer's device once the
    observation statistics are known; None trains on the extrinsic reward alone. The trainer pickles whole,
    envs included, which is how the command line checkpoints and resumes (`experiments.checkpoints`).

    Its methods read in the order one update calls them (`run_update`, then steps 1-4; the reward module's part,
    steps 2 and 5, is `intrinsic`'s, an `IntrinsicRewardLearner`); helpers come last.
    """

    def __init__(self, envs: gym.vector.VectorEnv, config: PPOConfig, reward_builder: RewardBuilder | None = None):
        if envs.num_envs != config.n_envs:
            raise ValueError(f"the vector env has {envs.num_envs} envs but config.n_envs = {config.n_envs}")
        if envs.metadata.get("autoreset_mode") != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError("PPOTrainer needs a vector env with autoreset_mode=AutoresetMode.SAME_STEP")
        seed_everything(config.seed)
        keep_freed_memory()  # large minibatches reuse freed memory instead of fresh pages (memory.py)
        self.envs, self.config = envs, config
        self.device = pick_device(config.device)
        self.obs_shape = envs.single_observation_space.shape
        self.obs_mean, self.obs_std = observation_stats(envs, config.obs_norm_steps, config.seed)
        self.obs, _ = envs.reset(seed=derived_seeds(config.seed, envs.num_envs, "training"))
        self.agent = ActorCritic(
            self.obs_shape,
            envs.single_action_space.n,
            config.hidden,
            torch.as_tensor(self.obs_mean),
            self.obs_std,
            config.conv,
            extrinsic_value=config.ext_coef != 0,
        ).to(self.device)
        if config.channels_last and len(self.obs_shape) == 3:
            self.agent.to(memory_format=torch.channels_last)
        self.optimiser = torch.optim.Adam(self.agent.parameters(), lr=config.lr, fused=True)  # one kernel for all tensors
        reward = reward_builder(self.obs_mean, self.obs_std, device=self.device) if reward_builder is not None else None
        if config.differentiable_coef and not differentiable.allows_term(reward):
            raise ValueError(
                f"differentiable_coef needs a reward differentiable in the action alone "
                f"({', '.join(differentiable.TERM_REWARDS)}), got {type(reward).__name__}"
            )
        self.intrinsic = IntrinsicRewardLearner(
            reward, reward_scaler(config.reward_norm, config.gamma_int), config, self.device
        )
        # step 5's policy loss, (ratio, advantage, clip) -> the scalar to minimise; notebook 03 puts the learner's here
        self.surrogate_loss = clipped_surrogate_loss
        self.visits = StateVisits() if config.count_states else None
        self.updates_done, self.steps_done = 0, 0
        self.running_return = np.zeros(config.n_envs)
        self.history: list[dict] = []

    def __setstate__(self, state: dict) -> None:
        """A trainer loaded from a checkpoint (unpickling builds it without __init__) sets the allocator too; one
        saved while the reward module and its scaler were the trainer's own attributes gets its `intrinsic` from them."""
        keep_freed_memory()
        if "intrinsic" not in state:
            reward, scaler = state.pop("reward"), state.pop("scaler")
            state["intrinsic"] = IntrinsicRewardLearner(reward, scaler, state["config"], state["device"])
        self.__dict__.update(state)

    @property
    def reward(self) -> IntrinsicReward | None:
        """The reward module (None: PPO on the extrinsic reward alone)."""
        return self.intrinsic.module

    @property
    def scaler(self) -> Callable[[np.ndarray], np.ndarray]:
        """What r_int is scaled by before its GAE (`normalize.reward_scaler`)."""
        return self.intrinsic.scaler

    def train(self, n_updates: int | None = None, progress: bool = True, desc: str = "PPO") -> list[dict]:
        """Run updates up to `n_updates` in all (default: config.n_updates), with a progress bar; return the history."""
        target = self.config.n_updates if n_updates is None else n_updates
        with tqdm(total=target, initial=self.updates_done, desc=desc, unit="update", disable=not progress) as bar:
            while self.updates_done < target:
                row = self.run_update()
                bar.update(1)
                bar.set_postfix(steps=row["steps"], sps=int(row["steps_per_second"]))
        return self.history

    def run_update(self, observe: Callable[[Rollout, np.ndarray], None] | None = None) -> dict[str, float]:
        """One PPO update, in CleanRL's order; returns the logged row. `observe(rollout, r_int)`, where given, sees
        each transition's reward as PPO is paid it (`paid`; a notebook's live measurement)."""
        cfg, clock = self.config, Stopwatch()
        rollout = self.collect()  # 1. n_steps in every env
        with clock.part():
            r_int, features = self.intrinsic_rewards(rollout)  # 2. the reward module scores every transition
        r_int = self.intrinsic.paid(rollout, r_int)
        if observe is not None:
            observe(rollout, r_int)
        r_int_scaled = self.scaler(r_int).astype(np.float32)  # the reference divides by its return's running std
        targets = self.advantages_and_returns(rollout, r_int_scaled)  # 3. the two GAEs, combined and normalised
        flat, logged = rollout.flattened(), defaultdict(list)
        for epoch in range(cfg.epochs):
            for i, index in enumerate(np.array_split(np.random.permutation(cfg.batch_size), cfg.n_minibatches)):
                losses = self.policy_step(flat, targets, index, features, measure=epoch == i == 0)  # 4. clipped loss, Adam
                if self.reward is not None:
                    with clock.part():
                        losses.update(self.intrinsic.learn(flat, features, index))  # 5. the reward module learns too
                for name, value in losses.items():
                    logged[name].append(value)
        r_int_after = self.intrinsic.rescored(rollout, features)
        self.updates_done += 1
        self.steps_done += cfg.batch_size
        return self._log(rollout, r_int, r_int_scaled, r_int_after, logged, clock)

    def collect(self) -> Rollout:
        """1. One rollout of n_steps in every env."""
        T, N = self.config.n_steps, self.config.n_envs
        arrays = {name: np.empty((T, N, *self.obs_shape), dtype=self.obs.dtype) for name in ("obs", "next_obs")}
        arrays |= {name: np.empty((T, N), dtype=np.float32) for name in ("logp", "value_int", "reward_ext")}
        arrays |= {
            "action": np.empty((T, N), dtype=np.int64),
            "done": np.empty((T, N), dtype=bool),
            "value_ext": np.empty((T, N), dtype=np.float32) if self.agent.value_ext is not None else None,
            "sticky": None,
        }
        finished = []
        for t in range(T):
            action, logp, value_ext, value_int = self.act(self.obs)
            action = action.cpu().numpy()
            next_obs, reward, terminated, truncated, info = self.envs.step(action)
            done = terminated | truncated
            arrays["obs"][t], arrays["next_obs"][t], arrays["action"][t], arrays["done"][t] = self.obs, next_obs, action, done
            if done.any() and self.config.episode_end_target == "final":
                arrays["next_obs"][t][done] = np.stack(info["final_obs"][done])
            marks = step_values(info, STICKY_MARK, done)
            if marks is not None:
                if arrays["sticky"] is None:
                    arrays["sticky"] = np.zeros((T, N), dtype=bool)
                arrays["sticky"][t] = marks
            arrays["logp"][t], arrays["value_int"][t], arrays["reward_ext"][t] = (
                logp.cpu().numpy(),
                value_int.cpu().numpy(),
                reward,
            )
            if value_ext is not None:
                arrays["value_ext"][t] = value_ext.cpu().numpy()
            self.running_return += reward
            finished.extend(self.running_return[done].tolist())
            self.running_return[done] = 0.0
            self.obs = next_obs
        self._check_finite("extrinsic reward from the environment", arrays["reward_ext"])
        self._check_finite("intrinsic value", arrays["value_int"])
        if arrays["value_ext"] is not None:
            self._check_finite("extrinsic value", arrays["value_ext"])
        return Rollout(**arrays, episode_returns=np.array(finished))

    def intrinsic_rewards(self, rollout: Rollout) -> tuple[np.ndarray, RolloutFeatures | None]:
        """2. The reward module's r_int for every transition of the rollout, [T, N] (zeros without a module),
        and the rollout's features phi(s), phi(s') [T * N, D], to reuse in every minibatch (`IntrinsicRewardLearner`)."""
        values, features = self.intrinsic.score(rollout)
        self._check_finite("intrinsic reward", values)
        return values, features

    def advantages_and_returns(self, rollout: Rollout, r_int_scaled: np.ndarray) -> Targets:
        """3. GAE of the non-episodic intrinsic return (no episode end cuts it) and, with a V_ext head, of the
        episodic extrinsic return; the advantage int_coef * A_int + ext_coef * A_ext, normalised over the batch."""
        cfg = self.config
        _, last_ext, last_int = self.evaluate(self.obs)
        no_ends = np.zeros_like(rollout.done)
        adv_int, ret_int = gae(r_int_scaled, rollout.value_int, last_int.cpu().numpy(), no_ends, cfg.gamma_int, cfg.gae_lambda)
        advantage, ret_ext = cfg.int_coef * adv_int, None
        if rollout.value_ext is not None:
            reward_ext = np.clip(rollout.reward_ext, -1, 1) if cfg.clip_ext_reward else rollout.reward_ext
            adv_ext, ret_ext = gae(
                reward_ext, rollout.value_ext, last_ext.cpu().numpy(), rollout.done, cfg.gamma, cfg.gae_lambda
            )
            advantage = advantage + cfg.ext_coef * adv_ext
            ret_ext = ret_ext.reshape(-1)
        self._check_finite("advantage", advantage)
        return Targets((advantage.reshape(-1) - advantage.mean()) / (advantage.std() + 1e-8), ret_int.reshape(-1), ret_ext)

    def policy_step(
        self, flat: Rollout, targets: Targets, index: np.ndarray, features: RolloutFeatures | None, measure: bool = False
    ) -> dict[str, float]:
        """4. One Adam step of the agent on a minibatch; with `measure`, also the differentiable term's gradient
        norm on the agent's parameters over the surrogate's (two more backward passes)."""
        cfg = self.config
        losses = self.losses(flat, targets, index, features)
        for name, value in losses.items():
            self._check_finite(name.replace("_", " "), value)
        logged = {k: v.item() for k, v in losses.items()}
        if cfg.differentiable_coef and measure:
            logged["differentiable_grad_ratio"] = differentiable.gradient_ratio(
                cfg.differentiable_coef * losses["differentiable_term"], losses["policy_loss"], self.agent.parameters()
            )
        self.optimiser.zero_grad(set_to_none=True)
        total = losses["policy_loss"] + cfg.vf_coef * losses["value_loss"] - cfg.ent_coef * losses["entropy"]
        if cfg.differentiable_coef:
            total = total - cfg.differentiable_coef * losses["differentiable_term"]
        total.backward()
        self.optimiser.step()
        return logged

    def losses(
        self, flat: Rollout, targets: Targets, index: np.ndarray, features: RolloutFeatures | None
    ) -> dict[str, torch.Tensor]:
        """PPO's losses on one minibatch: the clipped surrogate, the value losses (V_int's, and V_ext's where it
        exists), the entropy; with differentiable_coef, the differentiable term and its disagreement."""
        cfg = self.config
        with self._precision():
            logits, value_ext, value_int = self.agent(self._tensor(flat.obs[index]))
        logits, value_int = logits.float(), value_int.float()
        self._check_finite("policy's logits", logits)  # where a diverged policy shows first
        dist = Categorical(logits=logits)
        log_ratio = dist.log_prob(self._tensor(flat.action[index])) - self._tensor(flat.logp[index])
        ratio = log_ratio.exp()
        advantage = self._tensor(targets.advantage[index])
        policy_loss = self.surrogate_loss(ratio, advantage, cfg.clip)
        value_loss = ((value_int - self._tensor(targets.return_int[index])) ** 2).mean()
        if value_ext is not None:
            value_loss = value_loss + ((value_ext.float() - self._tensor(targets.return_ext[index])) ** 2).mean()
        losses = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": dist.entropy().mean()}
        if cfg.differentiable_coef:
            rows = torch.as_tensor(index, device=features.obs.device)
            losses.update(
                differentiable.balanced_disagreement_term(
                    self.reward, features.obs[rows], logits, policy_loss, self.agent.logits.weight
                )
            )
        with torch.no_grad():
            losses["approx_kl"] = ((ratio - 1) - log_ratio).mean()
        return losses

    def _log(
        self,
        rollout: Rollout,
        r_int: np.ndarray,
        r_int_scaled: np.ndarray,
        r_int_after: np.ndarray | None,
        logged: dict[str, list[float]],
        clock: Stopwatch,
    ) -> dict[str, float]:
        returns = rollout.episode_returns
        row = {
            "update": self.updates_done,
            "steps": self.steps_done,
            "episodes": len(returns),
            "extrinsic_return": float(returns.mean()) if len(returns) else float("nan"),
            "intrinsic_reward": float(r_int.mean()),
            "intrinsic_reward_scaled": float(r_int_scaled.mean()),
            **{name: float(np.mean(values)) for name, values in logged.items()},
            "steps_per_second": self.config.batch_size / clock.total,
            "reward_module_share": clock.inside / clock.total,
        }
        row |= self.intrinsic.measured(rollout, r_int, r_int_scaled, r_int_after)
        if self.visits is not None:
            row |= self.visits.add(rollout.obs.reshape(-1, *self.obs_shape))
        self.history.append(row)
        return row

    @torch.inference_mode()
    def act(self, obs: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """The sampled action, its log-probability and the values, for a batch of observations."""
        logits, value_ext, value_int = self.evaluate(obs)
        dist = Categorical(logits=logits)
        action = dist.sample()
        return action, dist.log_prob(action), value_ext, value_int

    @torch.inference_mode()
    def evaluate(self, obs: np.ndarray) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """The agent's logits, V_ext (None without the head) and V_int on a batch of observations, in fp32."""
        with self._precision():
            logits, value_ext, value_int = self.agent(self._tensor(obs))
        return logits.float(), None if value_ext is None else value_ext.float(), value_int.float()

    def _precision(self):
        return precision(self.device, self.config.bf16)

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(array, device=self.device)

    def _check_finite(self, what: str, value: np.ndarray | torch.Tensor) -> None:
        """Stop with the update and the quantity that went NaN or inf."""
        finite = torch.isfinite(value).all() if isinstance(value, torch.Tensor) else np.isfinite(value).all()
        if not finite:
            raise FloatingPointError(f"PPO update {self.updates_done + 1}: the {what} holds NaN or inf")


class IntrinsicRewardLearner:
    """The intrinsic reward's part of a PPO update: the reward module scores every transition of the rollout (step 2,
    `score`), PPO is paid that reward (`paid`), scaled before its GAE (`scaler`), the module learns on every
    minibatch beside the policy (step 5, `learn`), and, the update made, scores the rollout again (`rescored`).
    Without a module (None) r_int is 0 and nothing is learnt."""

    def __init__(
        self,
        module: IntrinsicReward | None,
        scaler: Callable[[np.ndarray], np.ndarray],
        config: PPOConfig,
        device: torch.device,
    ):
        self.module, self.scaler, self.device = module, scaler, device
        self.flattened_scoring, self.bf16 = config.scoring_reward == "flattened", config.bf16

    def score(self, rollout: Rollout) -> tuple[np.ndarray, RolloutFeatures | None]:
        """r_int for every transition, [T, N], and the rollout's features phi(s), phi(s') [T * N, D]."""
        T, N = rollout.action.shape
        if self.module is None:
            return np.zeros((T, N), dtype=np.float32), None
        with precision(self.device, self.bf16):
            features = rollout_features(self.module, rollout.obs, rollout.next_obs, rollout.done)
        return rollout_rewards(self.module, features, rollout.action.reshape(T * N)).reshape(T, N), features

    def paid(self, rollout: Rollout, r_int: np.ndarray) -> np.ndarray:
        """The r_int that PPO is paid, [T, N]: the module's, or with the transitions that change the score flattened
        to the others' mean (`scoring_reward="flattened"`, notebook 09's ablation of the pull toward the score)."""
        return flattened_on(rollout.reward_ext != 0, r_int) if self.flattened_scoring else r_int

    def learn(self, flat: Rollout, features: RolloutFeatures, index: np.ndarray) -> dict[str, float]:
        """5. One step of the reward module on a minibatch: on the rollout's features, or on the observations
        when the module learns its own features (ICM)."""
        with precision(self.device, self.bf16):
            if self.module.learns_features:
                return self.module.update(flat.obs[index], flat.action[index], flat.next_obs[index])
            rows = torch.as_tensor(index, device=features.obs.device)
            return self.module.update_from_features(features.obs[rows], flat.action[index], features.next_obs[rows])

    def rescored(self, rollout: Rollout, features: RolloutFeatures | None) -> np.ndarray | None:
        """The rollout's r_int that PPO is paid again, [T, N], from the reward module as this update left it (on the
        features taken before it): how far one update moves each transition's reward; None for a reward that learns
        its features. Under a forked RNG (of the device), so that a reward that samples (dropout) leaves training's
        random stream as it was."""
        if self.module is None or self.module.learns_features:  # ICM's features moved in the update: no like-for-like
            return None
        T, N = rollout.action.shape
        on_gpu = self.device.type == "cuda"
        devices = [self.device.index if self.device.index is not None else torch.cuda.current_device()] if on_gpu else []
        with torch.random.fork_rng(devices=devices, device_type=self.device.type):
            return self.paid(rollout, rollout_rewards(self.module, features, rollout.action.reshape(T * N)).reshape(T, N))

    def measured(
        self, rollout: Rollout, r_int: np.ndarray, r_int_scaled: np.ndarray, r_int_after: np.ndarray | None
    ) -> dict[str, float]:
        """The update's row of what PPO was paid where: on the transitions sticky actions replaced (where the env
        marks them) and on those that changed the score, against the others; and, rescored, how far the update moved
        each transition's reward."""
        row = {} if rollout.sticky is None else rewards_on_marked_transitions("sticky", rollout.sticky, r_int, r_int_scaled)
        row |= rewards_on_marked_transitions("scoring", rollout.reward_ext != 0, r_int, r_int_scaled)
        if r_int_after is not None:
            row |= reward_signal_and_noise(r_int, r_int_after)
        return row


def precision(device: torch.device, bf16: bool):
    """bf16 autocast where `bf16` asks for it, fp32 otherwise: of the agent's passes and of the reward module's encoder
    and training steps. The intrinsic reward itself is computed in fp32: eq. 1's variance of bf16 predictions would
    round small disagreements (bf16 keeps 8 bits of mantissa) to noise."""
    return torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16)


def observation_stats(envs: gym.vector.VectorEnv, n_steps: int, seed: int) -> tuple[np.ndarray, float]:
    """The reference's normaliser from about `n_steps` observations of a random agent: the per-pixel mean and
    one scalar std, the mean of the per-pixel stds (`normalize.observation_mean_std`)."""
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=derived_seeds(seed, envs.num_envs, "observation_stats"))
    seen = [obs]
    n_actions = envs.single_action_space.n
    for _ in range(max(1, n_steps // envs.num_envs)):
        obs, *_ = envs.step(rng.integers(n_actions, size=envs.num_envs))
        seen.append(obs)
    return observation_mean_std(np.concatenate(seen))


def rewards_on_marked_transitions(
    kind: str, marked: np.ndarray, r_int: np.ndarray, r_int_scaled: np.ndarray
) -> dict[str, float]:
    """The share of the rollout's transitions that `marked` picks out, and the mean intrinsic reward (raw and scaled)
    on those and on the others, under `kind`'s names (NaN where none is marked):
    - "sticky", the transitions whose action sticky actions replaced: where the paper's argument lives (section 3:
      prediction error keeps paying for a random outcome, disagreement stops once the models agree on its mean);
    - "scoring", those whose game score changed (r_ext != 0): the complex events of a deterministic game, where a
      model's residual error, not randomness, may keep prediction error paying (notebook 09's H1)."""

    def mean(values: np.ndarray, where: np.ndarray) -> float:
        return float(values[where].mean()) if where.any() else float("nan")

    return {
        f"{kind}_share": float(marked.mean()),
        f"intrinsic_reward_{kind}": mean(r_int, marked),
        f"intrinsic_reward_not_{kind}": mean(r_int, ~marked),
        f"intrinsic_reward_scaled_{kind}": mean(r_int_scaled, marked),
        f"intrinsic_reward_scaled_not_{kind}": mean(r_int_scaled, ~marked),
    }


def flattened_on(marked: np.ndarray, r_int: np.ndarray) -> np.ndarray:
    """`r_int` with the reward of every marked transition replaced by its mean over the unmarked ones: the rollout's
    reward with no pull toward the marked transitions (their ratio, `reward_ratio_on`, is 1), and the rest unchanged.
    Where every transition or none is marked, `r_int` as it is."""
    marked = np.asarray(marked, dtype=bool)
    if marked.all() or not marked.any():
        return r_int
    flattened = np.array(r_int, copy=True)
    flattened[marked] = r_int[~marked].mean()
    return flattened


def reward_ratio_on(marked: np.ndarray, r_int: np.ndarray) -> float:
    """The mean intrinsic reward of the transitions that `marked` picks out over that of the others (NaN where
    either side is empty): how much more a reward pays for, say, a transition that changed the score."""
    marked, r_int = np.asarray(marked, dtype=bool), np.asarray(r_int, dtype=np.float64)
    if not marked.any() or marked.all():
        return float("nan")
    return float(r_int[marked].mean() / r_int[~marked].mean())


def average_ranks(values: np.ndarray) -> np.ndarray:
    """The rank of each value, 1 for the smallest, tied values sharing the mean of the ranks they span (as
    `scipy.stats.rankdata` ranks them, without the import of scipy.stats that every run's process would pay)."""
    _, group, counts = np.unique(values, return_inverse=True, return_counts=True)
    last = np.cumsum(counts)  # each distinct value's last rank; its first is last - count + 1
    return ((2 * last - counts + 1) / 2)[group]


def reward_signal_and_noise(before: np.ndarray, after: np.ndarray) -> dict[str, float]:
    """How well a rollout's rewards tell its transitions apart against how much one update moves them: the std of
    r_int across the rollout's transitions (the signal PPO ranks states by), the std of each transition's change
    over the update (the noise a ranking must survive), and the rank correlation of the two scorings (notebook
    09's H3: a reward whose members converge may keep its spread below its update-to-update noise)."""
    before, after = np.asarray(before, dtype=np.float64).ravel(), np.asarray(after, dtype=np.float64).ravel()
    ranks_before, ranks_after = average_ranks(before), average_ranks(after)  # repeated transitions tie
    ranked = ranks_before.std() > 0 and ranks_after.std() > 0
    return {
        "reward_spread": float(before.std()),
        "reward_update_change": float((after - before).std()),
        "reward_rank_correlation": float(np.corrcoef(ranks_before, ranks_after)[0, 1]) if ranked else float("nan"),
    }


def clipped_surrogate_loss(ratio: torch.Tensor, advantage: torch.Tensor, clip: float) -> torch.Tensor:
    """PPO's policy loss (Schulman et al. 2017, eq. 7), to minimise:
    -mean(min(ratio * A, clip(ratio, 1 - eps, 1 + eps) * A))."""
    return -torch.min(ratio * advantage, ratio.clamp(1 - clip, 1 + clip) * advantage).mean()


def gae(
    rewards: np.ndarray, values: np.ndarray, last_value: np.ndarray, dones: np.ndarray, gamma: float, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation over a rollout [T, N]; `dones[t]` cuts the return after step t.

    Returns (advantages, returns). Pass all-False `dones` for a non-episodic return.
    """
    advantages = np.zeros_like(rewards, dtype=np.float32)
    running = np.zeros(rewards.shape[1], dtype=np.float32)
    for t in reversed(range(len(rewards))):
        next_value = last_value if t == len(rewards) - 1 else values[t + 1]
        carry = 1.0 - dones[t].astype(np.float32)
        delta = rewards[t] + gamma * next_value * carry - values[t]
        running = delta + gamma * lam * carry * running
        advantages[t] = running
    return advantages, advantages + values


class Stopwatch:
    """Seconds since it started, and seconds spent inside `with stopwatch.part():` blocks."""

    def __init__(self):
        self.started, self.inside = time.perf_counter(), 0.0

    @contextlib.contextmanager
    def part(self):
        start = time.perf_counter()
        yield
        self.inside += time.perf_counter() - start

    @property
    def total(self) -> float:
        return time.perf_counter() - self.started
