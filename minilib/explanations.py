"""Why each exercise comes out as it does: the explanation its check shows once the learner's answer is right.

A student copy (`make student`) carries no solution and no explanation in plain sight; a learner reaches each of these
by passing the exercise's check, and the teacher's copy shows it under the check too (its answers pass). Keyed by the
exercise's nbgrader grade_id. Markdown, rendered in the notebook (`checks.explain`).
"""

WHY: dict[str, str] = {
    # notebook 01
    "irreducible_error": (
        "The best prediction is the mean, $1/n$ on each of the $n$ dims that can light up. Each such dim is a "
        "Bernoulli($1/n$) variable with variance $\\frac1n(1 - \\frac1n)$; the other dims never move. Summed "
        "over the $n$ dims and averaged over all $d$: $(1 - 1/n)/d = 0.0875$ for $n = 8$, $d = 10$. From a 0, "
        "one outcome: 0."
    ),
    # notebook 01
    "noise_ratio_verdict": (
        "The whole interval lies above 0: every typical ratio it allows exceeds 1, so supported at this "
        "number of seeds. On the log scale a ratio of 1 is 0; the mean of the logs is the log of the "
        "geometric mean, which one extreme seed sways less than the plain mean."
    ),
    # notebook 02
    "tv_success_verdict": (
        "The estimate is positive, but the interval holds 0. With the TV the seeds spread widely (one "
        "disagreement seed ends never reaching the goal; some prediction-error seeds often do), so the "
        'difference could have either sign. Undecided is not "no difference": more seeds could settle it.'
    ),
    # notebook 03
    "clipped_loss": (
        "At $\\rho = 1.3 > 1 + \\epsilon$ with $A > 0$ the min picks the clipped term, a constant in the "
        "policy: the gradient is 0, so PPO stops pushing that action's probability up within one update. A "
        "ratio that moved the *wrong* way (down, with $A > 0$) keeps the unclipped term and its gradient, and "
        "is pulled back."
    ),
    # notebook 03
    "sticky_rewards": (
        "The squared-error optimum is the mean outcome $(1 - p, p)$. Prediction error, averaged over the two "
        "cells and expected over the coin: $(1 - p)\\,\\tfrac12[p^2 + p^2] + p\\,\\tfrac12[(1 - p)^2 + (1 - p)^2] "
        "= p(1 - p)$, $0.1875$ at $p = 0.25$. Every member converges to that mean, so their variance, the "
        "disagreement, goes to 0. Prediction error pays, for ever, for changing the action where the coin can "
        "undo it; disagreement only for what the models have not yet seen."
    ),
    # notebook 03
    "dropout_verdict": (
        "The estimate leans the paper's way, but the interval holds 0: five seeds do not separate the two, "
        "and a lean is not a finding."
    ),
    # notebook 04
    "held_out_verdict": (
        "The interval holds 0: on five seeds the two held-out rates cannot be told apart, though both are far "
        "above random's. Unlike the paper's 1%, REINFORCE curiosity did not collapse here."
    ),
    # notebook 05
    "st_direction": (
        "$\\nabla_a\\, a^\\top C a = 2 C a$, so at $e_j$ it is $2 C_{\\cdot j}$, and in expectation $2 \\sum_j "
        "\\pi_j C_{\\cdot j} = 2 C \\pi$.\n\n"
        "Against the exact $\\operatorname{diag}(C)$: component $i$ of $2 C\\pi$ is $2 \\sum_j \\pi_j C_{ij}$, "
        "the covariance of action $i$'s predictions with the actions the policy takes. The two are parallel "
        "when the covariances between different actions vanish and the policy is uniform ($2 C \\pi = "
        "\\tfrac{2}{A} \\operatorname{diag}(C)$). Where actions' predictions move together, the estimate "
        "credits every action that covaries with the sampled one: biased, whatever the number of samples; and "
        "one sample points at one column of $C$."
    ),
    # notebook 05
    "one_step_verdict": (
        "The interval holds 0.5: with one seed going left and the others right, five seeds cannot say that "
        "the one-step objective prefers a way; a mean above 0.5 is not evidence by itself. From horizon 6 "
        "every seed goes right."
    ),
    # notebook 06
    "term_verdict": (
        "The interval holds 0: on five fresh seeds the term at the tuned weight neither speeds PPO up nor "
        "slows it down by a margin the seeds can see. It is a second test, its weight chosen knowing the "
        "first's result, and it does not rescue the claim."
    ),
    # notebook 07
    "plain_verdict": (
        "The interval's low end lies below 1 (the run that never learns widens it): it holds 1, so five seeds "
        "cannot tell whether the straight-through policy is faster at all, though the estimate is about 2. "
        'Undecided is not "no difference": it says what these seeds can and cannot settle.'
    ),
    # notebook 08
    "target_verdict": (
        "The whole interval lies below 0: on these five seeds the authors' target *lowers* prediction error's "
        "score with sticky actions, the opposite of the claim. Asked to predict the random reset, its reward "
        "pays for the episode's end."
    ),
    # notebook 10
    "longest_budget_verdict": (
        "The interval holds 0: at the longest budget the runs reach, the last 100,000 of 3,000,000 steps, "
        "five seeds cannot tell the two rewards apart on sticky Breakout. The paper's claim is not shown "
        "there, and not refuted: that is what a longer run, or more seeds, would decide."
    ),
}
