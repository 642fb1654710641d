"""Run budgets: the default, the choice by name, an unknown name."""

import pytest

from minilib import budget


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
