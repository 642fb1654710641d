"""The deliberately wrong answers of the student copies' exercises (a slip that each exercise's check names), and the
one kernel that executes a student copy both with its exercise's slip and as it is (tests/conftest.py)."""

import copy
from dataclasses import dataclass

import nbformat


@dataclass(frozen=True)
class WrongAnswer:
    exercise: str  # the solution cell's nbgrader grade_id
    body: str  # what replaces the stub: a slip the exercise's check names
    live: tuple[str, ...]  # a line of each cell of the live run, from the one that picks whose function it uses


WRONG_ANSWERS = {
    "01_noisy_mnist": WrongAnswer(
        "my_disagreement",
        "return preds.var(dim=0).mean(dim=-1)  # K - 1: the unbiased variance",
        ("eq1, whose_eq1 = checks.in_use(", 'colours = {0: "tab:blue", 1: "tab:red"}'),
    ),
    "02_rewards_under_noise": WrongAnswer(
        "discounted_returns",
        "returns, running = np.zeros(len(rewards)), 0.0\n"
        "for t in reversed(range(len(rewards))):  # never cut at an episode's end\n"
        "    running = rewards[t] + gamma * running\n"
        "    returns[t] = running\n"
        "return returns",
        ("def library_returns(",),
    ),
    "03_ppo_atari": WrongAnswer(
        "clipped_loss",
        "return -torch.max(ratio * advantage, ratio.clamp(1 - clip, 1 + clip) * advantage).mean()",
        ("LIVE_STEPS = budget.pick(", "fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)"),
    ),
    "04_differentiable_tabletop": WrongAnswer(
        "my_straight_through",
        "return F.softmax(logits, dim=-1)  # no sample: soft forward",
        ("sample_actions, whose_sample = checks.in_use(",),
    ),
    "05_straight_through_and_beyond": WrongAnswer(
        "two_step",
        "first = ensemble(feat, straight_through(policy(feat)))\n"
        "imagined = first.mean(dim=0).detach()  # cut: a_0 no longer learns from the second step\n"
        "second = ensemble(imagined, straight_through(policy(imagined)))\n"
        "return disagreement(first) + discount * disagreement(second)",
        ("N_STATES, EXPLORED = 8, 5",),
    ),
    "06_differentiable_term_in_ppo": WrongAnswer(
        "my_welch",
        "a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)\n"
        "half = stats.norm.ppf(0.975) * np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))  # 1.96, not t\n"
        "return a.mean() - b.mean(), a.mean() - b.mean() - half, a.mean() - b.mean() + half",
        ("def library_welch(",),
    ),
    "07_method_or_setup": WrongAnswer(
        "my_samples_to_reach",
        'return next((float(row["samples"]) for row in rows if row["interaction_rate"] > rate), float("inf"))',
        ("to_reach, whose_count = checks.in_use(",),
    ),
    "08_mechanism_and_scale": WrongAnswer(
        "my_band_level",
        "return level / n_windows",
        ("scale_curve_runs = minatar.scale_runs()",),
    ),
    "09_why_disagreement_scores_lower": WrongAnswer(
        "scoring_ratio",
        "return r_int[r_ext == 0].mean() / r_int[r_ext != 0].mean()  # the other way up",
        ("def library_scoring_ratio(",),
    ),
}


def live_cells(notebook, wrong: WrongAnswer) -> list[int]:
    """The indices of the live run's cells."""
    return [next(i for i, c in enumerate(notebook.cells) if c.cell_type == "code" and line in c.source) for line in wrong.live]


# the generators the live runs draw from when they seed none: as they were where the exercise begins, for each run
SAVE_GENERATORS = (
    "import random as _random, numpy as _numpy, torch as _torch\n"
    "_generators_at_the_exercise = (_random.getstate(), _numpy.random.get_state(), _torch.get_rng_state())"
)
RESTORE_GENERATORS = (
    "_random.setstate(_generators_at_the_exercise[0])\n"
    "_numpy.random.set_state(_generators_at_the_exercise[1])\n"
    "_torch.set_rng_state(_generators_at_the_exercise[2])"
)


def executed_with_the_slip_first(student, wrong: WrongAnswer, execute) -> tuple[nbformat.NotebookNode, nbformat.NotebookNode]:
    """The student copy executed in one kernel, which runs the cells before the exercise once, then the exercise with the
    slip in its stub and the cells after it up to the live run's last, then, from the same state and generators, the
    exercise as it is and every cell after it. `execute(notebook, allow_errors=True)` executes a notebook in place.
    -> (the copy as it is, executed through; the copy with the slip, executed up to its live run's last cell): each
    with its cells where the copy has them, those before the exercise executed once for both."""
    exercise = next(i for i, c in enumerate(student.cells) if c.metadata.get("nbgrader", {}).get("grade_id") == wrong.exercise)
    live = live_cells(student, wrong)
    assert exercise < min(live), (wrong.exercise, "its live run comes before it")
    slipped = copy.deepcopy(student.cells[exercise : max(live) + 1])
    stub = "    raise NotImplementedError()"
    assert stub in slipped[0].source, slipped[0].source
    slipped[0].source = slipped[0].source.replace(stub, "\n".join("    " + line for line in wrong.body.splitlines()))
    before, as_it_is = student.cells[:exercise], student.cells[exercise:]
    kernel = copy.copy(student)
    kernel.cells = [*before, nbformat.v4.new_code_cell(SAVE_GENERATORS), *slipped]
    kernel.cells += [nbformat.v4.new_code_cell(RESTORE_GENERATORS), *as_it_is]
    execute(kernel, allow_errors=True)  # the cells are the same objects in the views below: their outputs are there
    not_yet, with_slip = copy.copy(student), copy.copy(student)
    not_yet.cells, with_slip.cells = [*before, *as_it_is], [*before, *slipped]
    return not_yet, with_slip
