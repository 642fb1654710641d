"""A learner's function drives the live run or measurement after its exercise: in a student copy, a deliberately
wrong answer (a slip its check names) changes what that run prints, against the same cells run with the exercise
not yet attempted (which use the library's function). The copy as it is runs through once at the quick budget (the
run that `test_student_copies` reads too); with the slip, up to the live run's last cell."""

import re
from dataclasses import dataclass

import nbformat
import pytest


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


# a throughput that a cell prints: other on every run, whatever the learner's function did
THROUGHPUT = re.compile(r"[\d.,]+ \w+/s\b")


def printed(notebook, indices: list[int]) -> tuple[str, list[str]]:
    """The text the cells printed, and the lines of it (and any error) that do not say whose function ran, each without
    its throughput: the run's outcome alone. Progress bars (stderr) are left out: their timings differ on every run."""
    outputs = [out for i in indices for out in notebook.cells[i].outputs]
    text = "".join(out.get("text", "") for out in outputs if out.get("name") == "stdout")
    errors = [f"{out['ename']}: {out['evalue']}" for out in outputs if out.get("output_type") == "error"]
    lines = [THROUGHPUT.sub("", line) for line in text.splitlines() if "yours" not in line and "the library's" not in line]
    return text, lines + errors


def with_the_slip(path, wrong: WrongAnswer, execute):
    """The student copy with the slip in its exercise's stub, executed up to the live run's last cell: the same cells
    as the copy executed with no attempt ran before them, so that the slip is all that differs."""
    notebook = nbformat.read(path, as_version=4)
    cell = next(c for c in notebook.cells if c.metadata.get("nbgrader", {}).get("grade_id") == wrong.exercise)
    stub = "    raise NotImplementedError()"
    assert stub in cell.source, cell.source
    cell.source = cell.source.replace(stub, "\n".join("    " + line for line in wrong.body.splitlines()))
    notebook.cells = notebook.cells[: max(live_cells(notebook, wrong)) + 1]
    return execute(notebook, path.parent, allow_errors=True)


@pytest.mark.parametrize("name", sorted(WRONG_ANSWERS))
def test_a_wrong_answer_changes_what_the_live_run_after_its_exercise_shows(
    student_dir, executed_student_copy, notebook_at_quick_budget, name
):
    wrong = WRONG_ANSWERS[name]
    not_yet_copy = executed_student_copy(name)  # with no traceback: the library's function ran the live cells through
    not_yet, not_yet_lines = printed(not_yet_copy, live_cells(not_yet_copy, wrong))
    slipped = with_the_slip(student_dir / f"{name}.ipynb", wrong, notebook_at_quick_budget)
    with_slip, slip_lines = printed(slipped, live_cells(slipped, wrong))
    assert "the library's, until you attempt the exercise" in not_yet, not_yet
    assert "yours, which its check does not pass yet" in with_slip, with_slip
    assert slip_lines != not_yet_lines, (not_yet, with_slip)
