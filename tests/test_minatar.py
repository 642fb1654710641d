"""MinAtar: the env (registered, deterministic without sticky actions, sticky at the asked rate), the agent
that learns on it from intrinsic reward alone, and the claims computed from its runs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import minilib.envs
from minilib import statistics
from minilib.envs.minatar import make_minatar
from minilib.experiments import minatar
from minilib.experiments.minatar import MinAtarConfig, MinAtarRun
from minilib.experiments.results import Run, load_runs
from minilib.seeding import has_fast_bf16


@pytest.mark.parametrize("env_id", sorted(minilib.envs.MINATAR_IDS))
def test_every_minatar_game_is_registered_and_passes_gymnasiums_checks(env_id):
    env = gym.make(env_id).unwrapped
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == env.observation_space.shape and obs.shape[1:] == (10, 10)
    assert set(np.unique(obs)) <= {0, 1} and obs.any()
    assert env.render().shape == (10, 10, 3)


def _play(game, sticky, seed, actions):
    env = make_minatar(game, sticky=sticky)
    frames = [env.reset(seed=seed)[0]]
    executed = []
    for action in actions:
        frames.append(env.step(action)[0])
        executed.append(env.actions.index(env.game.last_action))
    return np.stack(frames), np.array(executed)


@pytest.mark.parametrize("game", minatar.CLAIM_GAMES)
def test_without_sticky_actions_the_claim_games_are_decided_by_their_start_and_the_actions(game):
    actions = np.random.default_rng(0).integers(make_minatar(game).action_space.n, size=300)
    first, executed = _play(game, 0.0, 7, actions)
    again, _ = _play(game, 0.0, 7, actions)
    assert (first == again).all() and (executed == actions).all()


def test_sticky_actions_repeat_the_previous_action_at_the_asked_rate():
    actions = np.random.default_rng(1).integers(3, size=6000)
    for sticky in (0.0, 0.25, 0.5):
        _, executed = _play("breakout", sticky, 0, actions)
        previous, asked, done = executed[:-1], actions[1:], executed[1:]
        other = asked != previous  # the steps that ask for another action than the one last executed
        assert abs((done[other] == previous[other]).mean() - sticky) < 0.03


def test_bad_games_and_probabilities_are_refused_with_the_choices():
    with pytest.raises(ValueError, match="unknown MinAtar game 'pong': choose one of Breakout, Asterix"):
        make_minatar("pong")
    with pytest.raises(ValueError, match="between 0 and 1"):
        make_minatar("breakout", sticky=1.5)
    assert MinAtarConfig.for_budget("quick", game="SpaceInvaders").game == "space_invaders"


def _breakout_run_on_disagreement(seed: int, **ppo_settings) -> list[dict]:
    # 24 PPO updates of the course sizes (49,152 agent steps): the score never reaches the agent, yet staying
    # alive and breaking bricks is what keeps its forward models surprised
    config = MinAtarConfig.for_budget(
        "course", game="breakout", reward="disagreement", sticky=True, total_steps=49_152, seed=seed, ppo=ppo_settings
    )
    run = MinAtarRun(config)
    assert all(getattr(run.trainer.config, name) == value for name, value in ppo_settings.items())
    while not run.done:
        run.next_row()
    return run.rows


def test_it_learns_an_agent_on_disagreement_alone_outscores_a_random_one_at_breakout():
    # above the random agent's mean score by four standard errors of that mean (64 episodes)
    random_scores = minatar.random_agent_returns("breakout", sticky=True)
    floor = random_scores.mean() + 4 * random_scores.std(ddof=1) / np.sqrt(len(random_scores))
    assert minatar.final_score(_breakout_run_on_disagreement(seed=0)) > floor


@pytest.mark.skipif(not has_fast_bf16(), reason="this CPU computes no bfloat16 in hardware (AVX512-BF16 or AMX)")
def test_it_learns_in_bf16_as_well_as_in_fp32_five_seeds_each():
    # the gate of PPOConfig.bf16: with the networks under bf16 autocast the agent still learns, and neither its
    # learning curve (the whole run's mean score) nor its final score is shown worse than fp32's by the claims' rule
    # (reversed: the bootstrap interval of bf16 - fp32 over the five seeds lies wholly below 0). Not shown worse is
    # not shown as good: five seeds bound the difference only to about +-0.1 of a score near 1.5
    random_score = minatar.random_agent_returns("breakout", sticky=True).mean()
    runs = {bf16: [_breakout_run_on_disagreement(seed, bf16=bf16) for seed in range(5)] for bf16 in (False, True)}
    for share in (1.0, minatar.FINAL_SHARE):
        scores = {bf16: [minatar.final_score(rows, share) for rows in runs[bf16]] for bf16 in runs}
        difference = statistics.bootstrap(statistics.difference_of_means, scores[True], scores[False])
        assert difference.above() != "reversed", (share, difference)
    for bf16, arm in runs.items():
        assert np.mean([minatar.final_score(rows) for rows in arm]) > 2 * random_score, bf16


def test_ppo_settings_given_to_a_budget_are_added_to_its_own_not_put_in_their_place():
    config = MinAtarConfig.for_budget("course", game="breakout", ppo=dict(bf16=True))
    ppo_config = config.ppo_config()
    assert ppo_config.bf16 and ppo_config.hidden == 128 and ppo_config.conv == minatar.MINATAR_CONV and ppo_config.n_envs == 16


def _rows(scores_per_update, episodes=4):
    return [
        {"steps": 1000 * (i + 1), "episodes": episodes if np.isfinite(s) else 0, "extrinsic_return": s}
        for i, s in enumerate(scores_per_update)
    ]


def _run(rows, game="breakout", reward="disagreement", sticky=True, seed=0, differentiable_coef=0.0):
    config = MinAtarConfig.for_budget(
        "quick", game=game, reward=reward, sticky=sticky, seed=seed, differentiable_coef=differentiable_coef
    )
    return Run(config.run_name, config, rows, {})


def test_the_final_score_is_the_episode_weighted_mean_of_the_last_fifth_and_ignores_updates_without_an_end():
    rows = _rows([100.0] * 8 + [float("nan"), 3.0])
    rows[-1]["episodes"] = 2
    assert minatar.final_score(rows) == 3.0
    rows[-2] = {"steps": 9000, "episodes": 6, "extrinsic_return": 1.0}
    assert minatar.final_score(rows) == pytest.approx((6 * 1.0 + 2 * 3.0) / 8)
    with pytest.raises(ValueError, match="no episode ended"):
        minatar.final_score(_rows([1.0] * 8 + [float("nan")] * 2))


def test_the_claims_are_differences_of_final_scores_whose_intervals_give_the_verdict():
    # disagreement keeps its score with sticky actions (4, 5, 6); prediction error loses it (from 5, 6, 7 to 1, 2, 3)
    final = {
        ("disagreement", True): [4, 5, 6],
        ("prediction_error", True): [1, 2, 3],
        ("disagreement", False): [4, 5, 6],
        ("prediction_error", False): [5, 6, 7],
    }
    runs = [
        _run(_rows([score] * 5), reward=reward, sticky=sticky, seed=seed)
        for (reward, sticky), scores in final.items()
        for seed, score in enumerate(scores)
    ]
    found = minatar.claims(runs, games=("breakout",))
    assert found["breakout sticky: D - PE, sticky on"].estimate == pytest.approx(3.0)
    assert found["breakout sticky: D - PE, sticky on"].above() == "supported"
    assert found["breakout sanity: D - PE, sticky off"].estimate == pytest.approx(-1.0)
    assert found["breakout sticky hurts PE more"].estimate == pytest.approx(4.0)
    assert isinstance(found["breakout sticky hurts PE more"], statistics.Interval)


def test_the_differentiable_term_runs_on_minatar_beside_disagreement_only_and_its_runs_are_told_apart(tmp_path):
    from minilib.__main__ import main

    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    run = ["minatar", "--game", "breakout", "--reward", "disagreement", "--steps", "1024"]
    for extra in ([], ["--differentiable-coef", "1"]):
        main([*dirs, *run, *extra])
    (plain,), (differentiable,) = (
        load_runs("minatar", "quick", tmp_path / "r", differentiable_coef=coef) for coef in (0.0, 1.0)
    )
    assert (
        plain.name == "breakout-disagreement-sticky-seed0"
        and differentiable.name == "breakout-disagreement-differentiable1-sticky-seed0"
    )
    assert differentiable.rows[-1]["differentiable_disagreement"] > 0 and "differentiable_disagreement" not in plain.rows[-1]
    assert load_runs("minatar", "quick", tmp_path / "r", seed=(1,)) == []
    with pytest.raises(ValueError, match=r"needs a reward differentiable in the action alone \(disagreement\)"):
        MinAtarConfig.for_budget("quick", reward="prediction_error", differentiable_coef=1.0)


def test_the_differentiable_claims_compare_the_whole_run_and_its_end():
    # with the term: 1 early, 5 late; alone: 0 early, 5 late (each seed 0.1 above or not). Faster (the whole run's mean
    # score), the same at the end
    def runs(early, late, seeds):
        return [_run(_rows([early + 0.1 * (seed % 2)] * 5 + [late + 0.1 * (seed % 2)] * 5), seed=seed) for seed in seeds]

    found = minatar.differentiable_claims(runs(0.0, 5.0, range(5)), runs(1.0, 5.0, range(5, 10)), games=("breakout",))
    faster, final = found["breakout: PPO + term - PPO, learns faster"], found["breakout: PPO + term - PPO, final"]
    assert faster.estimate == pytest.approx(3.06 - 2.54) and final.estimate == pytest.approx(5.06 - 5.04)
    assert faster.above() == "supported" and final.above() == "undecided"


def test_the_tuned_weight_is_the_one_with_the_highest_whole_run_score_over_both_games_and_every_weight_must_have_run():
    def runs(coef, breakout, space_invaders):
        return [
            _run(_rows([score] * 10), game=game, differentiable_coef=coef)
            for game, score in (("breakout", breakout), ("space_invaders", space_invaders))
        ]

    by_coef = {0.01: runs(0.01, 4.0, 8.0), 0.1: runs(0.1, 3.0, 10.0), 1.0: runs(1.0, 0.5, 2.0)}
    assert minatar.best_differentiable_coef([run for found in by_coef.values() for run in found]) == 0.1
    tie = {**by_coef, 0.1: runs(0.1, 4.0, 8.0)}
    assert (
        minatar.best_differentiable_coef([run for found in tie.values() for run in found]) == 0.01
    )  # a tie: the smaller weight
    with pytest.raises(ValueError, match="make minatar-differentiable-tuning"):
        minatar.best_differentiable_coef(by_coef[0.01] + by_coef[1.0])
