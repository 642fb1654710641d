"""A learner's function drives the live run or measurement after its exercise: in a student copy, a deliberately
wrong answer (a slip its check names) changes what that run prints, against the same cells run with the exercise
not yet attempted (which use the library's function). Each notebook's setup cells, the exercise and the live run's
cells run at the quick budget; the cells between them, which the live run does not need, are skipped."""

from dataclasses import dataclass

import nbformat
import pytest
from nbclient import NotebookClient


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


def cells_to_run(notebook, wrong: WrongAnswer) -> tuple[list[int], list[int]]:
    """(every code cell to run, the live run's cells): the setup cells before the first exercise, the exercise, the
    live run's."""
    cells = notebook.cells
    first_exercise = next(i for i, c in enumerate(cells) if c.metadata.get("nbgrader", {}).get("solution"))
    exercise = next(i for i, c in enumerate(cells) if c.metadata.get("nbgrader", {}).get("grade_id") == wrong.exercise)
    live = [next(i for i, c in enumerate(cells) if c.cell_type == "code" and line in c.source) for line in wrong.live]
    setup = [i for i in range(first_exercise) if cells[i].cell_type == "code"]
    return setup + [exercise] + live, live


def printed(notebook, indices: list[int]) -> tuple[str, list[str], list[str]]:
    """The text the cells printed, the lines of it (and any error) that do not say whose function ran, the errors."""
    outputs = [out for i in indices for out in notebook.cells[i].outputs]
    text = "".join(out.get("text", "") for out in outputs)
    errors = [f"{out['ename']}: {out['evalue']}" for out in outputs if out.get("output_type") == "error"]
    lines = [line for line in text.splitlines() if "yours" not in line and "the library's" not in line]
    return text, lines + errors, errors


def execute(path, answer: str | None, wrong: WrongAnswer, monkeypatch):
    notebook = nbformat.read(path, as_version=4)
    run, live = cells_to_run(notebook, wrong)
    if answer is not None:
        cell = next(c for c in notebook.cells if c.metadata.get("nbgrader", {}).get("grade_id") == wrong.exercise)
        stub = "    raise NotImplementedError()"
        assert stub in cell.source, cell.source
        cell.source = cell.source.replace(stub, "\n".join("    " + line for line in answer.splitlines()))
    notebook.cells = [
        c if i in run or c.cell_type != "code" else nbformat.v4.new_markdown_cell("") for i, c in enumerate(notebook.cells)
    ]
    for variable, value in (("MINILIB_BUDGET", "quick"), ("OMP_NUM_THREADS", "1"), ("MKL_NUM_THREADS", "1")):
        monkeypatch.setenv(variable, value)
    NotebookClient(
        notebook, timeout=600, kernel_name="python3", allow_errors=True, resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    return printed(notebook, live)


@pytest.mark.parametrize("name", sorted(WRONG_ANSWERS))
def test_a_wrong_answer_changes_what_the_live_run_after_its_exercise_shows(student_dir, name, monkeypatch):
    wrong = WRONG_ANSWERS[name]
    not_yet, not_yet_lines, not_yet_errors = execute(student_dir / f"{name}.ipynb", None, wrong, monkeypatch)
    with_slip, slip_lines, _ = execute(student_dir / f"{name}.ipynb", wrong.body, wrong, monkeypatch)
    assert not not_yet_errors, not_yet_errors  # before an attempt the library's function runs the live cells through
    assert "the library's, until you attempt the exercise" in not_yet, not_yet
    assert "yours, which its check does not pass yet" in with_slip, with_slip
    assert slip_lines != not_yet_lines, (not_yet, with_slip)
