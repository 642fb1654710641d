"""Run budgets: `quick` (CI, seconds), `course` (a laptop CPU, minutes; the default), `paper` (the paper's sizes)."""

from __future__ import annotations

import os
from typing import TypeVar

BUDGETS = ("quick", "course", "paper")
ENV_VAR = "MINILIB_BUDGET"
DEFAULT = "course"

T = TypeVar("T")


def current() -> str:
    """The budget named by the MINILIB_BUDGET environment variable (default `course`)."""
    name = os.environ.get(ENV_VAR, DEFAULT).strip().lower() or DEFAULT
    return validate(name)


def validate(name: str) -> str:
    """Return `name` if it is a known budget, else raise a ValueError naming the three."""
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}: {ENV_VAR} must be one of {', '.join(BUDGETS)}")
    return name


def resolve(name: str | None = None) -> str:
    """`name` if given (checked), else the current budget."""
    return validate(name) if name else current()


def pick(*, quick: T, course: T, paper: T, budget: str | None = None) -> T:
    """The value for the current budget (or for `budget` when given)."""
    name = validate(budget) if budget is not None else current()
    return {"quick": quick, "course": course, "paper": paper}[name]
