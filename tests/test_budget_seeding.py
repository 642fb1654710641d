import numpy as np
import pytest
import torch

from minilib import budget, seeding


def test_budget_defaults_to_course(monkeypatch):
    monkeypatch.delenv("MINILIB_BUDGET", raising=False)
    assert budget.current() == "course"


@pytest.mark.parametrize("name", budget.BUDGETS)
def test_pick_returns_the_value_of_the_current_budget(monkeypatch, name):
    monkeypatch.setenv("MINILIB_BUDGET", name)
    assert budget.current() == name
    assert budget.pick(quick=1, course=2, paper=3) == {"quick": 1, "course": 2, "paper": 3}[name]


def test_unknown_budget_names_the_three(monkeypatch):
    monkeypatch.setenv("MINILIB_BUDGET", "huge")
    with pytest.raises(ValueError, match="quick, course, paper"):
        budget.current()
    with pytest.raises(ValueError, match="quick, course, paper"):
        budget.pick(quick=1, course=2, paper=3, budget="tiny")


def test_seed_everything_repeats_torch_and_numpy():
    seeding.seed_everything(3)
    first = (torch.rand(4), np.random.rand(4))
    generator = seeding.seed_everything(3)
    second = (torch.rand(4), np.random.rand(4))
    assert torch.equal(first[0], second[0]) and np.array_equal(first[1], second[1])
    assert isinstance(generator, np.random.Generator)


def test_seed_must_be_a_non_negative_integer():
    with pytest.raises(ValueError, match="non-negative integer"):
        seeding.seed_everything(-1)


def test_device_auto_is_the_cpu_without_cuda_and_unknown_names_fail():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert seeding.device("auto").type == expected
    with pytest.raises(ValueError, match="auto, cpu, cuda"):
        seeding.device("tpu")
