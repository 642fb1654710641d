import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import minilib.envs  # noqa: F401  (registers the environments)
from minilib.envs import ENVIRONMENTS, NoisyMNIST


@pytest.fixture(scope="module")
def train_env(mnist):
    return NoisyMNIST("train", mnist=mnist)


@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
def test_registered_environments_pass_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)


def test_a_zero_moves_to_a_different_zero_and_a_one_to_classes_2_to_9(train_env):
    train_env.reset(seed=0)
    zeros, ones = train_env.by_class[0], train_env.by_class[1]
    next_of_zeros = [train_env.next_index(int(i)) for i in np.repeat(zeros[:20], 20)]
    assert all(train_env.labels[j] == 0 for j in next_of_zeros)
    assert all(j != i for i, j in zip(np.repeat(zeros[:20], 20), next_of_zeros))
    next_labels = {int(train_env.labels[train_env.next_index(int(i))]) for i in np.repeat(ones[:20], 50)}
    assert next_labels == set(range(2, 10))


def test_episode_is_one_step_and_labels_are_reported(train_env):
    obs, info = train_env.reset(seed=1)
    assert obs.shape == (28, 28) and obs.dtype == np.uint8 and info["label"] in (0, 1)
    start = info["label"]
    next_obs, reward, terminated, truncated, info = train_env.step(0)
    assert terminated and not truncated and reward == 0.0
    assert (info["label"] == 0) if start == 0 else (2 <= info["label"] <= 9)
    with pytest.raises(RuntimeError, match="call reset"):
        train_env.step(0)


def test_start_classes_are_balanced(train_env):
    train_env.reset(seed=2)
    _, _, starts = train_env.sample_transitions(4000)
    assert 0.45 < starts.mean() < 0.55


def test_held_out_images_are_never_in_the_training_split(mnist):
    train, held_out = NoisyMNIST("train", mnist=mnist), NoisyMNIST("held_out", mnist=mnist)
    train_bytes = {image.tobytes() for image in train.images}
    assert not any(image.tobytes() in train_bytes for image in held_out.images)
    held_out.reset(seed=0)
    obs, next_obs, _ = held_out.sample_transitions(200)
    assert not any(image.tobytes() in train_bytes for image in np.concatenate([obs, next_obs]))


def test_bad_arguments_name_the_choices(mnist):
    with pytest.raises(ValueError, match="train, held_out"):
        NoisyMNIST("test", mnist=mnist)
    env = NoisyMNIST(mnist=mnist)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="Discrete"):
        env.step(3)
    with pytest.raises(ValueError, match="start_class must be 0, 1 or None"):
        env.sample_transitions(4, start_class=5)
