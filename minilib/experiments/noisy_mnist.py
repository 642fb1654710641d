"""The Noisy MNIST experiment (paper section 5.2 A and its figure).

A 5-member ensemble (disagreement, eq. 1) and a single forward model (prediction error) learn online
from the agent's stream of Noisy MNIST transitions, in the feature space of an MNIST classifier. At
intervals both rewards are measured on held-out class-0 and class-1 images.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from minilib import budget, rewards
from minilib.data import held_out_split, load_mnist
from minilib.envs.noisy_mnist import DETERMINISTIC_CLASS, STOCHASTIC_CLASS, NoisyMNIST
from minilib.nets import ClassProbabilities, DigitClassifier
from minilib.seeding import seed_everything

METHODS = ("disagreement", "prediction_error")
START_CLASSES = (DETERMINISTIC_CLASS, STOCHASTIC_CLASS)


@dataclass
class NoisyMnistConfig:
    """What one Noisy MNIST experiment runs; `for_budget` gives the quick, course and paper sizes."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # one full run (classifier, ensemble, single model) per seed
    n_updates: int = 2000  # gradient steps; each consumes `batch_size` fresh transitions of the stream
    batch_size: int = 64  # transitions the agent visits between two updates
    n_eval: int = 500  # held-out transitions per start class at each measurement
    n_eval_points: int = 40  # measurements along the run
    k: int = 5  # ensemble members (the paper's 5)
    hidden: int = 128  # width of each residual forward model (the reference uses 512 for Atari)
    n_blocks: int = 1  # residual blocks per forward model (the reference uses 4 for Atari)
    keep_prob: float = 0.8  # Bernoulli keep probability of each member's per-sample loss mask
    lr: float = 1e-3  # Adam learning rate of the forward models (the authors' 1e-4 learns too slowly for these runs)
    classifier_epochs: int = 20  # epochs of the feature classifier on the training images
    held_out_fraction: float = 0.2  # share of each class kept for evaluation only
    split_seed: int = 0  # fixes which images are held out

    @classmethod
    def for_budget(cls, name: str | None = None) -> "NoisyMnistConfig":
        return budget.pick(
            quick=cls(seeds=(0, 1, 2), n_updates=100, n_eval=200, n_eval_points=16, classifier_epochs=3),
            course=cls(),
            paper=cls(seeds=tuple(range(10)), n_updates=20000, hidden=512, n_blocks=4, lr=1e-4, n_eval=1000),
            budget=name,
        )


@dataclass
class NoisyMnistResult:
    """Curves of one experiment: `curves[method][start_class]` is [n_seeds, n_points]."""

    config: NoisyMnistConfig
    states_visited: np.ndarray
    curves: dict[str, dict[int, np.ndarray]]
    irreducible_error: dict[int, float]  # mean over dims of Var[phi(s') | start class], held-out images
    classifier_accuracy: list[float] = field(default_factory=list)

    def at(self, method: str, start_class: int, point: int) -> np.ndarray:
        """The reward of `method` on `start_class` at measurement `point`, one value per seed."""
        return self.curves[method][start_class][:, point]


def train_digit_classifier(
    images: np.ndarray, labels: np.ndarray, epochs: int, batch_size: int = 64, lr: float = 1e-3
) -> DigitClassifier:
    """Fit the classifier whose class probabilities are the features phi (paper section 4)."""
    classifier = DigitClassifier()
    optimiser = torch.optim.Adam(classifier.parameters(), lr=lr)
    x, y = torch.as_tensor(images), torch.as_tensor(labels)
    for _ in range(epochs):
        order = torch.randperm(len(x))
        for start in range(0, len(x), batch_size):
            batch = order[start : start + batch_size]
            loss = nn.functional.cross_entropy(classifier(x[batch]), y[batch])
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
    return classifier.eval()


def measurement_steps(n_updates: int, n_points: int) -> np.ndarray:
    """Update counts at which to measure: dense early (where the curves move), even later, always 0 and the end."""
    early = np.geomspace(1, n_updates, n_points // 2)
    even = np.linspace(0, n_updates, n_points - n_points // 2)
    return np.unique(np.concatenate([[0, n_updates], early, even]).astype(int))


def classification_features(
    config: NoisyMnistConfig, mnist: tuple[np.ndarray, np.ndarray]
) -> tuple[ClassProbabilities, float]:
    """phi(x) = class probabilities of a classifier fit on the training images; also its held-out accuracy."""
    images, labels = mnist
    train_index, held_out_index = held_out_split(labels, config.held_out_fraction, config.split_seed)
    classifier = train_digit_classifier(images[train_index], labels[train_index], config.classifier_epochs)
    with torch.no_grad():
        predicted = classifier(torch.as_tensor(images[held_out_index])).argmax(-1).numpy()
    return ClassProbabilities(classifier), float((predicted == labels[held_out_index]).mean())


def irreducible_error(next_features: torch.Tensor) -> float:
    """The least prediction error any forward model can reach: Var[phi(s') | s], averaged over dims.

    In Noisy MNIST s' does not depend on which 0 or which 1 was seen, so the variance over the next
    states of one start class is that conditional variance. The best forward model predicts their mean.
    """
    return float(next_features.var(dim=0, unbiased=False).mean())


def run_seed(
    config: NoisyMnistConfig,
    seed: int,
    mnist: tuple[np.ndarray, np.ndarray],
    progress=None,
    eq1: Callable[[torch.Tensor], torch.Tensor] = rewards.disagreement,
):
    """One seed: returns `(curves[method][class] -> [n_points], irreducible error per class, accuracy)`; the
    ensemble's reward is measured by `eq1` (eq. 1, from the members' predictions [K, B, D] to [B])."""
    seed_everything(seed)
    features, accuracy = classification_features(config, mnist)
    shared = dict(
        encoder=features,
        feat_dim=features.classifier.n_classes,
        n_actions=1,
        hidden=config.hidden,
        n_blocks=config.n_blocks,
        lr=config.lr,
    )
    models = {
        "disagreement": rewards.make("disagreement", k=config.k, keep_prob=config.keep_prob, eq1=eq1, **shared),
        "prediction_error": rewards.make("prediction_error", **shared),
    }

    split = dict(mnist=mnist, held_out_fraction=config.held_out_fraction, split_seed=config.split_seed)
    stream, evaluation = NoisyMNIST("train", **split), NoisyMNIST("held_out", **split)
    stream.reset(seed=seed)
    evaluation.reset(seed=10_000 + seed)
    eval_sets = {c: evaluation.sample_transitions(config.n_eval, start_class=c) for c in START_CLASSES}
    with torch.no_grad():
        irreducible = {c: irreducible_error(features(torch.as_tensor(eval_sets[c][1]))) for c in START_CLASSES}

    steps = measurement_steps(config.n_updates, config.n_eval_points)
    curves = {m: {c: np.zeros(len(steps)) for c in START_CLASSES} for m in METHODS}
    no_action = np.zeros(config.batch_size, dtype=np.int64)
    done = 0
    for point, target in enumerate(steps):
        for _ in range(target - done):
            obs, next_obs, _ = stream.sample_transitions(config.batch_size)
            for model in models.values():
                model.update(obs, no_action, next_obs)
            if progress is not None:
                progress.update(1)
        done = target
        for c, (obs, next_obs, _) in eval_sets.items():
            act = np.zeros(len(obs), dtype=np.int64)
            for method, model in models.items():
                curves[method][c][point] = model.reward(obs, act, next_obs).mean().item()
    return curves, irreducible, accuracy


def run(
    config: NoisyMnistConfig | None = None,
    mnist: tuple[np.ndarray, np.ndarray] | None = None,
    eq1: Callable[[torch.Tensor], torch.Tensor] = rewards.disagreement,
) -> NoisyMnistResult:
    """Every seed of the experiment, with one progress bar over all updates; `eq1` measures the ensemble's
    reward (notebook 01 passes the learner's own, so that a wrong eq. 1 shows in its figure)."""
    config = config or NoisyMnistConfig.for_budget()
    mnist = mnist if mnist is not None else load_mnist()
    per_seed, irreducible, accuracy = [], [], []
    with tqdm(total=config.n_updates * len(config.seeds), desc="Noisy MNIST updates", unit="update") as progress:
        for seed in config.seeds:
            curves, floor, acc = run_seed(config, seed, mnist, progress, eq1)
            per_seed.append(curves)
            irreducible.append(floor)
            accuracy.append(acc)
    stacked = {m: {c: np.stack([s[m][c] for s in per_seed]) for c in START_CLASSES} for m in METHODS}
    return NoisyMnistResult(
        config=config,
        states_visited=measurement_steps(config.n_updates, config.n_eval_points) * config.batch_size,
        curves=stacked,
        irreducible_error={c: float(np.mean([f[c] for f in irreducible])) for c in START_CLASSES},
        classifier_accuracy=accuracy,
    )


def claim_ratios(result: NoisyMnistResult) -> dict[str, np.ndarray]:
    """The numbers the paper's claim is about, one value per seed (end = last measurement).

    - `disagreement_end_over_start_{c}`: how far disagreement fell on class c;
    - `disagreement_class_factor`: larger over smaller end disagreement of the two classes;
    - `prediction_error_stochastic_over_deterministic`: end prediction error, class 1 over class 0.
    """
    d, p = "disagreement", "prediction_error"
    end0, end1 = result.at(d, 0, -1), result.at(d, 1, -1)
    return {
        "disagreement_end_over_start_0": end0 / result.at(d, 0, 0),
        "disagreement_end_over_start_1": end1 / result.at(d, 1, 0),
        "disagreement_class_factor": np.maximum(end0, end1) / np.minimum(end0, end1),
        "prediction_error_stochastic_over_deterministic": result.at(p, 1, -1) / result.at(p, 0, -1),
    }
