"""MinAtar: the env (registered, deterministic without sticky actions, sticky at the asked rate), the agent
that learns on it from intrinsic reward alone, and the claims computed from its runs."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import minilib.envs
from minilib import statistics
from minilib.envs.minatar import make_minatar
from minilib.experiments import minatar
from minilib.experiments.finished import Run
from minilib.experiments.minatar import MinAtarConfig, MinAtarRun
from minilib.experiments.results import load_runs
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


def _above_random_at_breakout() -> float:
    # the random agent's mean score and four standard errors of that mean (64 episodes)
    random_scores = minatar.random_agent_returns("breakout", sticky=True)
    return random_scores.mean() + 4 * random_scores.std(ddof=1) / np.sqrt(len(random_scores))


def test_it_learns_an_agent_on_disagreement_alone_outscores_a_random_one_at_breakout():
    # the mean of three seeds: one seed's path is not the method's (another CPU's rounding takes another path, and on an
    # AMD EPYC seed 0 ends at 0.84, below the bar of 0.92, where seeds 1-3 end at 1.11-1.15)
    scores = [minatar.final_score(_breakout_run_on_disagreement(seed)) for seed in range(3)]
    assert np.mean(scores) > _above_random_at_breakout(), scores


@pytest.mark.skipif(not has_fast_bf16(), reason="this CPU computes no bfloat16 in hardware (AVX512-BF16 or AMX)")
def test_it_learns_in_bf16_as_well_as_in_fp32_five_seeds_each():
    # the gate of PPOConfig.bf16: with the networks under bf16 autocast the agent still learns, and neither its
    # learning curve (the whole run's mean score) nor its final score is shown worse than fp32's by the claims' rule
    # (reversed: the Welch interval of bf16 - fp32 over the five seeds lies wholly below 0). Not shown worse is
    # not shown as good: five seeds bound the difference only to about +-0.1 of a score near 1.5
    runs = {bf16: [_breakout_run_on_disagreement(seed, bf16=bf16) for seed in range(5)] for bf16 in (False, True)}
    for share in (1.0, minatar.FINAL_SHARE):
        scores = {bf16: [minatar.final_score(rows, share) for rows in runs[bf16]] for bf16 in runs}
        difference = statistics.difference(scores[True], scores[False])
        assert difference.above() != "reversed", (share, difference)
    for bf16, arm in runs.items():
        assert np.mean([minatar.final_score(rows) for rows in arm]) > _above_random_at_breakout(), bf16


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


def test_each_step_says_whether_sticky_actions_replaced_the_agents_action():
    # at sticky 1 every step repeats the action played before, the no-op of the reset: a step is marked exactly where
    # the agent asked for another action; at 0.25, where the executed action is not the asked one
    actions = np.random.default_rng(2).integers(3, size=400)
    for sticky in (1.0, 0.25, 0.0):
        env = make_minatar("breakout", sticky=sticky)
        env.reset(seed=0)
        marks, replaced = [], []
        for action in actions:
            marks.append(env.step(int(action))[-1]["sticky_replaced"])
            replaced.append(env.game.last_action != env.actions[int(action)])
        assert marks == replaced
        if sticky == 1.0:
            assert marks == list(actions != 0)
        elif sticky == 0.25:
            assert 0.1 < np.mean(marks) < 0.25
    assert not any(marks)  # sticky 0


def test_ppo_rows_log_the_reward_on_sticky_transitions_apart_and_the_two_means_make_the_whole():
    config = MinAtarConfig.for_budget("quick", game="breakout", reward="prediction_error", sticky=True, seed=0)
    row = MinAtarRun(config).next_row()
    share = row["sticky_share"]
    assert 0.05 < share < 0.4  # a quarter of the steps draw a repeat, of which some repeat another action
    for raw in ("intrinsic_reward", "intrinsic_reward_scaled"):
        parts = share * row[f"{raw}_sticky"] + (1 - share) * row[f"{raw}_not_sticky"]
        assert parts == pytest.approx(row[raw], rel=1e-5)


def test_the_sticky_marks_of_an_episodes_last_step_come_from_its_own_step_not_the_reset():
    # at sticky 1 the mark is "the agent asked for another action than the no-op": known for every step, the last of
    # each 3-step episode too (whose info the vector env moves to final_info)
    from functools import partial

    from minilib import ppo
    from minilib.envs.vector import make_vector_env

    envs = make_vector_env(partial(make_minatar, "breakout", 1.0, episode_cap=3), 4)
    trainer = ppo.PPOTrainer(envs, ppo.PPOConfig.for_budget("quick", n_envs=4, n_steps=12, n_minibatches=2, total_steps=48))
    rollout = trainer.collect()
    assert rollout.done.sum() == 16
    np.testing.assert_array_equal(rollout.sticky, rollout.action != 0)


def _sticky_rows(ratio, shares=0.2, n=10):
    return [
        {
            "steps": 1000 * (i + 1),
            "sticky_share": shares,
            "intrinsic_reward_sticky": ratio,
            "intrinsic_reward_not_sticky": 1.0,
        }
        for i in range(n)
    ]


def test_the_mechanism_claims_compare_each_rewards_sticky_over_other_reward_at_each_window():
    runs = [
        _run(_sticky_rows(ratio + 0.1 * seed), reward=reward, seed=seed)
        for reward, ratio in (("prediction_error", 3.0), ("disagreement", 1.0))
        for seed in range(4)
    ]
    found = minatar.mechanism_claims(runs, games=("breakout",), width=5000)
    assert list(found) == [(0, 5000), (5000, 10000)]
    claims = found[5000, 10000]
    assert claims["breakout prediction_error: sticky / other reward"].estimate == pytest.approx(3.15)
    assert claims["breakout prediction_error: sticky / other reward"].above(1.0) == "supported"
    assert claims["breakout: PE ratio - D ratio"].estimate == pytest.approx(2.0)
    assert claims["breakout: PE ratio - D ratio"].above() == "supported"
    letters = minatar.letters_in_time(found, against=lambda name: 1.0 if "sticky / other" in name else 0.0)
    assert letters["breakout prediction_error: sticky / other reward"] == "SS"
    # disagreement's ratios 1.0-1.3 over four seeds: above 0 surely, above 1 not shown
    assert letters["breakout disagreement: sticky / other reward"] == "uu"
    assert minatar.letters_in_time(found)["breakout disagreement: sticky / other reward"] == "SS"


def test_the_scale_claims_score_each_window_and_stop_at_the_shortest_run():
    final = {
        ("disagreement", True): 4,
        ("prediction_error", True): 2,
        ("disagreement", False): 5,
        ("prediction_error", False): 5,
    }
    runs = [
        _run(_rows([score + 0.1 * seed] * (10 if seed else 6)), reward=reward, sticky=sticky, seed=seed)
        for (reward, sticky), score in final.items()
        for seed in range(3)
    ]
    found = minatar.claims_by_window(runs, games=("breakout",), width=3000)
    assert list(found) == [(0, 3000), (3000, 6000)]  # the seed-0 runs end at 6,000 steps
    # a shorter run of a reward the claims do not read (the grid's ICM runs) does not cut the curve short
    icm = _run(_rows([1.0] * 2), reward="icm", sticky=True, seed=0)
    assert list(minatar.claims_by_window([*runs, icm], games=("breakout",), width=3000)) == list(found)
    # nor does a shorter run of a game outside `games` (the grid's Freeway runs stop at its length)
    freeway = _run(_rows([1.0] * 2), reward="disagreement", sticky=True, seed=0, game="freeway")
    assert list(minatar.claims_by_window([*runs, freeway], games=("breakout",), width=3000)) == list(found)
    assert found[3000, 6000]["breakout sticky: D - PE, sticky on"].estimate == pytest.approx(2.0)
    assert found[0, 3000]["breakout sticky hurts PE more"].estimate == pytest.approx(2.0)


def test_the_action_effect_is_measured_in_the_grids_features_and_is_zero_where_no_action_matters(monkeypatch):
    found = minatar.action_effect_on_features("breakout", n_states=15, budget="quick")
    assert 0 < found["between_actions"] < found["over_a_step"]  # Breakout's paddle moves: the actions differ
    torch.rand(7)  # torch's own generator moved on: the features' random network is still the seed's
    assert minatar.action_effect_on_features("breakout", n_states=15, budget="quick") == found
    # with every action played as the no-op, the outcomes of all actions are one
    monkeypatch.setattr(minatar, "make_minatar", lambda game, sticky=0.0: _NoOpOnly(make_minatar(game, sticky=sticky)))
    assert minatar.action_effect_on_features("breakout", n_states=15, budget="quick")["between_actions"] == 0.0


class _NoOpOnly(gym.Wrapper):
    def step(self, action):
        return self.env.step(0)


def test_runs_are_cut_after_the_first_row_that_reaches_the_grids_length():
    run = _run(_rows([1.0] * 10))
    (cut,) = minatar.first_steps([run], 3500)
    assert [row["steps"] for row in cut.rows] == [1000, 2000, 3000, 4000] and len(run.rows) == 10
    with pytest.raises(ValueError, match="before 20000"):
        minatar.first_steps([run], 20_000)


def test_the_grid_runs_are_the_grids_seeds_of_ppo_alone_cut_at_the_grids_length(monkeypatch):
    asked = {}

    def read_runs(experiment, config_class, budget, results_dir=None, **where):
        asked.update(where, experiment=experiment, config_class=config_class, budget=budget, results_dir=results_dir)
        return [_run(_rows([1.0] * 10), seed=seed) for seed in where["seed"]]

    monkeypatch.setattr(minatar, "read_runs", read_runs)
    monkeypatch.setattr(minatar, "GRID_STEPS", 3500)
    grid = minatar.grid_runs()
    assert asked == dict(
        experiment="minatar",
        config_class=minatar.MinAtarConfig,
        budget="course",
        results_dir=None,
        seed=minatar.REPORTED_SEEDS,
        differentiable_coef=0.0,
        episode_end_target="final",
    )
    assert [run.rows[-1]["steps"] for run in grid] == [4000] * 5
    assert [minatar.cell_scores(grid, "breakout", "disagreement", True)] == [[1.0] * 5]


def test_the_scale_runs_are_read_from_their_own_folder_and_only_once_all_40_reach_the_scale_length(monkeypatch, tmp_path):
    cells = [
        (game, reward, sticky, seed)
        for game in minatar.SCALE_GAMES
        for reward in minatar.COMPARED_REWARDS
        for sticky in (True, False)
        for seed in minatar.REPORTED_SEEDS
    ]
    made, asked = {cell: 12 for cell in cells}, {}  # rows of 1,000 steps

    def read_runs(experiment, config_class, budget, results_dir=None, **where):
        asked.update(where, experiment=experiment, results_dir=results_dir)
        return [_run(_rows([1.0] * rows), *cell) for cell, rows in made.items()]

    monkeypatch.setattr(minatar, "read_runs", read_runs)
    monkeypatch.setattr(minatar, "SCALE_STEPS", 9_500)
    assert [run.rows[-1]["steps"] for run in minatar.scale_runs(tmp_path)] == [10_000] * 40  # cut at the first row past 9,500
    assert asked == dict(
        experiment="minatar",
        results_dir=tmp_path,
        game=minatar.SCALE_GAMES,
        reward=minatar.COMPARED_REWARDS,
        seed=minatar.REPORTED_SEEDS,
        differentiable_coef=0.0,
        episode_end_target="final",
    )
    minatar.scale_runs()
    assert asked["results_dir"] == minatar.SCALE_RESULTS_DIR
    made[cells[7]] = 9  # complete, but made to fewer steps than the scale curve's
    with pytest.raises(ValueError, match="39 of the scale curve's 40 runs .* is missing, the first space_invaders disagr"):
        minatar.scale_runs(tmp_path)
    del made[cells[0]]
    with pytest.raises(ValueError, match="38 of .* 2 are missing, the first space_invaders disagreement sticky seed 1"):
        minatar.scale_runs(tmp_path)
    made[cells[0]], made[cells[7]] = 12, 12
    original = read_runs

    def doubled(experiment, config_class, budget, results_dir=None, **where):
        return [*original(experiment, config_class, budget, results_dir, **where), _run(_rows([2.0] * 10), *cells[39])]

    monkeypatch.setattr(minatar, "read_runs", doubled)
    with pytest.raises(ValueError, match="40 of .* 1 is made twice, the first breakout prediction_error no sticky seed 5"):
        minatar.scale_runs(tmp_path)


def test_the_sanity_claim_is_read_against_a_fifth_of_the_gap_above_a_random_agent_and_the_sticky_claim_against_0():
    # disagreement at 9 and prediction error at 10 on every seed, a random agent at 0: the margin is 0.2 x 10 = 2, so
    # a lag of 1 is "as good as" (supported) while the same lag with sticky actions reverses "larger"
    scores = {("disagreement", False): 9.0, ("prediction_error", False): 10.0, ("disagreement", True): 4.0}
    scores[("prediction_error", True)] = 5.0
    runs = [
        _run(_rows([score + 0.1 * seed] * 10), reward=reward, sticky=sticky, seed=seed)
        for (reward, sticky), score in scores.items()
        for seed in range(1, 6)
    ]
    margins = minatar.sanity_margins(runs, {"breakout": 0.0})
    assert margins == {"breakout": pytest.approx(0.2 * (10.3 - 0.0))}  # the mean of 10.1, ..., 10.5
    verdicts = minatar.claim_verdicts(minatar.claims(runs, games=("breakout",)), margins)
    assert verdicts["breakout sanity: D - PE, sticky off"] == "supported"
    assert verdicts["breakout sticky: D - PE, sticky on"] == "reversed"
    far_behind = minatar.claim_verdicts(minatar.claims(runs, games=("breakout",)), {"breakout": 0.5})
    assert far_behind["breakout sanity: D - PE, sticky off"] == "reversed"  # a lag of 1 is more than a margin of 0.5
