"""Seeds: seed_everything repeats a run, devices by name, and runs of different seeds share no environment stream
(every vector env of the project, and the held-out test)."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from minilib import seeding
from minilib.envs import AtariVector, Tabletop2D
from minilib.experiments import atari, noisy_tv, tabletop


def test_seed_everything_repeats_torch_and_numpy():
    seeding.seed_everything(3)
    first = (torch.rand(4), np.random.rand(4))
    generator = seeding.seed_everything(3)
    second = (torch.rand(4), np.random.rand(4))
    assert torch.equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    assert isinstance(generator, np.random.Generator)


@pytest.mark.parametrize("seed", [-1, seeding.MAX_SEED + 1])
def test_seed_must_be_a_whole_number_that_torch_takes(seed):
    with pytest.raises(ValueError, match=f"whole number from 0 to {seeding.MAX_SEED}, got {seed}"):
        seeding.seed_everything(seed)
    torch.manual_seed(seeding.MAX_SEED)  # the largest is torch's own bound


def test_device_auto_is_the_cpu_without_cuda_and_unknown_names_fail():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert seeding.device("auto").type == expected
    with pytest.raises(ValueError, match="auto, cpu, cuda"):
        seeding.device("tpu")


def test_derived_seeds_are_repeatable_and_disjoint_across_runs_and_streams():
    assert seeding.derived_seeds(0, 16, "training") == seeding.derived_seeds(0, 16, "training")
    drawn = [
        set(seeding.derived_seeds(seed, 16, *stream))
        for seed in (0, 1, 2)
        for stream in (("training",), ("tables", 0), ("tables", 1))
    ]
    assert all(len(s) == 16 for s in drawn) and len(set().union(*drawn)) == 16 * len(drawn)
    assert all(0 <= s < seeding.SEED_BOUND for s in drawn[0])
    with pytest.raises(ValueError, match="non-negative integer"):
        seeding.derived_seeds(-1, 4)


def _recording_resets(monkeypatch, cls):
    """Every seed list that `cls.reset` is called with, in order."""
    seen, original = [], cls.reset

    def reset(self, *, seed=None, options=None):
        seen.append(list(seed) if seed is not None and not isinstance(seed, int) else seed)
        return original(self, seed=seed, options=options)

    monkeypatch.setattr(cls, "reset", reset)
    return seen


def _seeds_of_two_runs(build, seen):
    by_run = []
    for seed in (0, 1):
        seen.clear()
        build(seed)
        assert seen and all(isinstance(s, list) for s in seen), seen
        by_run.append({s for seeds in seen for s in seeds})
    return by_run


def test_two_seeds_of_the_maze_share_no_env_seed(monkeypatch):
    seen = _recording_resets(monkeypatch, gym.vector.SyncVectorEnv)
    first, second = _seeds_of_two_runs(lambda s: noisy_tv.NoisyTVRun(noisy_tv.NoisyTVConfig.for_budget("quick", seed=s)), seen)
    assert len(first) == 2 * 8 and not first & second  # the random agent's warm-up and training streams, 8 envs each


def test_two_seeds_of_an_atari_run_share_no_emulator_seed(monkeypatch):
    seen = _recording_resets(monkeypatch, AtariVector)
    first, second = _seeds_of_two_runs(
        lambda s: atari.AtariRun(atari.AtariConfig.for_budget("quick", game="Pong", seed=s)), seen
    )
    assert len(first) == 2 * 8 and not first & second


def test_two_seeds_of_a_tabletop_run_share_no_table_seed_and_a_resume_draws_new_ones(monkeypatch):
    seen = _recording_resets(monkeypatch, gym.vector.SyncVectorEnv)
    first, second = _seeds_of_two_runs(
        lambda s: tabletop.TabletopRun(tabletop.TabletopConfig.for_budget("quick", seed=s)), seen
    )
    assert not first & second
    run = tabletop.TabletopRun(tabletop.TabletopConfig.for_budget("quick", samples=8, log_every=4))
    run.next_row()
    seen.clear()
    run.__setstate__(run.__getstate__())  # what loading a checkpoint does
    assert not set(seen[0]) & first


def test_the_held_out_test_of_two_seeds_meets_other_tables_and_other_random_actions(monkeypatch):
    resets, actions = _recording_resets(monkeypatch, Tabletop2D), []
    step = Tabletop2D.step
    monkeypatch.setattr(Tabletop2D, "step", lambda self, action: actions.append(int(action)) or step(self, action))
    drawn = {}
    for method in ("random", "reinforce_curiosity"):
        for seed in (0, 1):
            run = tabletop.TabletopRun(tabletop.TabletopConfig.for_budget("quick", method=method, seed=seed))
            resets.clear(), actions.clear()
            tabletop.evaluate(run, steps=20, reset_every=10)
            drawn[method, seed] = (list(resets), list(actions))
    assert drawn["random", 0][0] != drawn["random", 1][0] and drawn["random", 0][1] != drawn["random", 1][1]
    assert drawn["random", 0][0] == drawn["reinforce_curiosity", 0][0]  # every method of a seed meets the same tables
