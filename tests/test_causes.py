"""Notebook 09's measurements and verdict rules: the reward on scoring transitions, the reward's signal against its
change in one update, the distinct states of a rollout, the tuning's choice, and each hypothesis' verdict."""

import argparse
import dataclasses
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from minilib import normalize, ppo, statistics
from minilib.experiments import causes, minatar
from minilib.experiments.finished import Run
from minilib.experiments.minatar import MinAtarConfig, MinAtarRun
from minilib.visits import StateVisits, state_digests


def _scoring_rows(shares, on, off):
    return [
        {"steps": 1000 * (i + 1), "scoring_share": s, "intrinsic_reward_scoring": a, "intrinsic_reward_not_scoring": b}
        for i, (s, a, b) in enumerate(zip(shares, on, off))
    ]


def test_the_scoring_ratio_of_a_hand_made_stream_weighs_each_rows_means_by_its_transitions():
    # two rows: 10% scoring transitions paid 3 (others 1), then 30% paid 6 (others 2); a row without any scoring
    # transition (its mean NaN) counts only on the other side. Scoring: (0.1*3 + 0.3*6) / 0.4 = 5.25; others:
    # (0.9*1 + 0.7*2 + 1.0*1.5) / 2.6 = 3.8 / 2.6
    rows = _scoring_rows([0.1, 0.3, 0.0], [3.0, 6.0, float("nan")], [1.0, 2.0, 1.5])
    assert minatar.scoring_reward_ratio(rows, 0, 3000) == pytest.approx(5.25 / (3.8 / 2.6))
    assert minatar.scoring_reward_ratio(rows, 1000, 2000) == pytest.approx(3.0)  # the second row alone
    with pytest.raises(ValueError, match="no transition was scoring"):
        minatar.scoring_reward_ratio(rows, 2000, 3000)
    with pytest.raises(ValueError, match="runs made before it was logged"):
        minatar.scoring_reward_ratio([{"steps": 1000, "sticky_share": 0.1}], 0, 1000)


def test_a_rows_rewards_on_marked_transitions_are_the_means_over_exactly_those_transitions():
    r_int = np.array([[1.0, 2.0], [3.0, 4.0]])
    marked = np.array([[True, False], [False, False]])
    found = ppo.rewards_on_marked_transitions("scoring", marked, r_int, 2 * r_int)
    assert found == {
        "scoring_share": 0.25,
        "intrinsic_reward_scoring": 1.0,
        "intrinsic_reward_not_scoring": 3.0,
        "intrinsic_reward_scaled_scoring": 2.0,
        "intrinsic_reward_scaled_not_scoring": 6.0,
    }
    assert np.isnan(
        ppo.rewards_on_marked_transitions("scoring", ~np.ones((2, 2), bool), r_int, r_int)["intrinsic_reward_scoring"]
    )


def _capture(trainer, name, into):
    method = getattr(trainer, name)

    def captured(*args):
        into[name] = method(*args)
        return into[name]

    setattr(trainer, name, captured)


def test_a_minatar_run_logs_the_reward_on_the_transitions_whose_score_changed():
    # through the path the experiments build: the rollout's own rewards and scores, caught as the update makes them
    run = MinAtarRun(MinAtarConfig.for_budget("quick", game="breakout", reward="prediction_error", sticky=False, seed=3))
    seen = {}
    for name in ("collect", "intrinsic_rewards"):
        _capture(run.trainer, name, seen)
    row = run.next_row()
    scoring = seen["collect"].reward_ext != 0
    r_int = seen["intrinsic_rewards"][0]
    assert scoring.any() and not scoring.all()  # a random agent breaks some bricks in 512 steps
    assert row["scoring_share"] == scoring.mean()
    assert row["intrinsic_reward_scoring"] == pytest.approx(r_int[scoring].mean())
    assert row["intrinsic_reward_not_scoring"] == pytest.approx(r_int[~scoring].mean())
    distinct = len({o.tobytes() for o in seen["collect"].obs.reshape(-1, *seen["collect"].obs.shape[2:])})
    assert row["distinct_states"] == row["new_states"] == row["states_seen"] == distinct


def _config_from_flags(given: str, budget: str = "quick") -> MinAtarConfig:
    """The config that the MinAtar command line builds from `given`, as `python -m minilib minatar` does."""
    return MinAtarConfig.from_flags(_minatar_parser().parse_args(given.split()), budget)


def _minatar_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    MinAtarConfig.add_flags(parser)
    return parser


def test_flattening_pays_the_marked_transitions_the_others_mean_and_leaves_the_rest():
    r_int = np.array([[1.0, 5.0], [2.0, 9.0], [3.0, 4.0]])
    marked = np.array([[False, True], [False, True], [False, False]])
    flattened = ppo.flattened_on(marked, r_int)
    assert flattened[marked].tolist() == [2.5, 2.5]  # (1 + 2 + 3 + 4) / 4
    assert flattened[~marked].tolist() == r_int[~marked].tolist() and r_int[0, 1] == 5.0  # the module's copy kept
    assert ppo.reward_ratio_on(marked, flattened) == pytest.approx(1.0)
    for none_or_all in (np.zeros_like(marked), np.ones_like(marked)):
        assert ppo.flattened_on(none_or_all, r_int).tolist() == r_int.tolist()


def test_a_flattened_minatar_run_pays_no_more_for_a_scoring_transition_than_for_another():
    # through the command line's path: the flag, the config's name, and the row the run logs
    config = _config_from_flags("--game breakout --reward prediction_error --no-sticky --seed 3 --scoring-reward flattened")
    assert config.run_name == "breakout-prediction_error-scoring-flattened-nosticky-seed3"
    run = MinAtarRun(config)
    seen = {}
    for name in ("collect", "intrinsic_rewards"):
        _capture(run.trainer, name, seen)
    row = run.next_row()
    scoring, r_int = seen["collect"].reward_ext != 0, seen["intrinsic_rewards"][0]
    assert row["scoring_share"] == scoring.mean() > 0
    assert row["intrinsic_reward_scoring"] == pytest.approx(row["intrinsic_reward_not_scoring"])  # no pull left
    assert r_int[scoring].mean() != pytest.approx(r_int[~scoring].mean())  # where the module's reward had one
    assert row["intrinsic_reward_not_scoring"] == pytest.approx(r_int[~scoring].mean())  # the others paid as scored
    with pytest.raises(ValueError, match="choose one of as_scored, flattened"):
        ppo.PPOConfig(scoring_reward="zeroed")


def test_the_ablations_verdict_follows_the_rule_written_before_its_runs():
    def found(cost, lead_left):
        return {
            "space_invaders: PE flattened - PE score": _interval(*cost),
            "space_invaders: D - PE flattened score": _interval(*lead_left),
        }

    assert causes.ablation_verdict(found((-6, -2), (-3, 2)), "space_invaders") == "supported"
    assert causes.ablation_verdict(found((-6, -2), (-9, -4)), "space_invaders") == "refuted"  # the lead survives
    assert causes.ablation_verdict(found((-1, 2), (-9, -4)), "space_invaders") == "refuted"
    assert causes.ablation_verdict(found((-1, 2), (-3, 2)), "space_invaders") == "open"  # flattening cost nothing seen


def test_rescoring_the_rollout_after_the_update_leaves_training_as_it_was():
    # dropout disagreement samples its masks when it scores: the rescoring runs under a forked RNG, so every
    # training quantity is what it is without the rescoring (each run made whole before the next: they share the
    # global generators that seed_everything sets)
    config = MinAtarConfig.for_budget("quick", game="breakout", reward="dropout_disagreement", sticky=True, seed=1)

    def rows(rescoring: bool) -> list[dict]:
        run = MinAtarRun(config)
        if not rescoring:
            run.trainer.intrinsic.rescored = lambda rollout, features: None
        return [run.next_row() for _ in range(3)]

    with_rescoring, without = rows(True), rows(False)
    assert "reward_update_change" in with_rescoring[-1] and "reward_update_change" not in without[-1]
    for a, b in zip(with_rescoring, without):
        for key in ("policy_loss", "value_loss", "entropy", "forward_loss", "intrinsic_reward", "extrinsic_return"):
            assert a[key] == b[key], key


def test_the_rewards_signal_and_noise_are_its_spread_and_its_change_in_one_update():
    before = np.array([1.0, 2.0, 3.0, 4.0])
    found = ppo.reward_signal_and_noise(before, before + np.array([0.1, -0.1, 0.1, -0.1]))
    assert found["reward_spread"] == pytest.approx(before.std())
    assert found["reward_update_change"] == pytest.approx(0.1)
    assert found["reward_rank_correlation"] == pytest.approx(1.0)
    assert ppo.reward_signal_and_noise(before, before[::-1])["reward_rank_correlation"] == pytest.approx(-1.0)
    assert np.isnan(ppo.reward_signal_and_noise(np.ones(4), before)["reward_rank_correlation"])  # no ranking to keep


def test_the_ranks_of_a_rewards_scorings_are_scipys_with_ties_sharing_their_mean_rank():
    from scipy.stats import rankdata

    rng = np.random.default_rng(0)
    for values in (rng.normal(size=50), rng.integers(0, 5, size=50).astype(float), np.ones(3), np.array([2.0])):
        np.testing.assert_array_equal(ppo.average_ranks(values), rankdata(values))


def test_distinct_states_are_counted_once_and_a_pickled_counter_goes_on_counting():
    grid = np.zeros((5, 3, 3), dtype=bool)
    grid[1, 0, 0] = grid[2, 1, 1] = grid[4, 1, 1] = True  # states 0 = 3, 2 = 4, and 1: three distinct
    visits = StateVisits()
    assert visits.add(grid) == {"distinct_states": 3, "new_states": 3, "states_seen": 3}
    resumed = pickle.loads(pickle.dumps(visits))
    more = grid[:2].copy()
    more[0, 2, 2] = True  # one new state, one seen before
    assert resumed.add(more) == {"distinct_states": 2, "new_states": 1, "states_seen": 4}


def test_a_states_digest_is_the_same_in_another_process_whatever_its_hash_seed():
    grid = np.arange(12, dtype=np.uint8).reshape(2, 6) % 5 == 0
    script = (
        "import numpy as np; from minilib.visits import state_digests; "
        "print(state_digests(np.arange(12, dtype=np.uint8).reshape(2, 6) % 5 == 0).tolist())"
    )
    other = subprocess.run(
        [sys.executable, "-c", script], env={**os.environ, "PYTHONHASHSEED": "12345"}, capture_output=True, text=True
    )
    assert other.stdout.strip() == str(state_digests(grid).tolist())
    assert len(set(state_digests(grid).tolist())) == 2


def test_the_reward_normalisations_scale_by_the_running_std_the_rollouts_or_not_at_all():
    rewards = np.random.default_rng(0).exponential(size=(16, 4))
    assert normalize.reward_scaler("rollout_std", 0.99)(rewards).std() == pytest.approx(1.0, rel=1e-6)
    np.testing.assert_array_equal(normalize.reward_scaler("none", 0.99)(rewards), rewards)
    assert isinstance(normalize.reward_scaler("running_std", 0.99), normalize.IntrinsicRewardScaler)
    with pytest.raises(ValueError, match="running_std, rollout_std, none"):
        normalize.reward_scaler("max", 0.99)
    with pytest.raises(ValueError, match="choose one of running_std"):
        ppo.PPOConfig(reward_norm="max")


def test_a_varied_setting_names_the_run_and_the_grids_name_stays_as_it_was():
    def name(**settings):
        return MinAtarConfig.for_budget(
            "course", game="breakout", reward="disagreement", sticky=False, seed=21, **settings
        ).run_name

    assert name() == "breakout-disagreement-nosticky-seed21"
    assert name(forward_hidden=512) == "breakout-disagreement-hidden512-nosticky-seed21"
    assert name(reward_lr=3e-4, ppo=dict(ent_coef=0.01)) == "breakout-disagreement-rewardlr0.0003-ent0.01-nosticky-seed21"
    assert name(ppo=dict(reward_norm="none")) == "breakout-disagreement-norm-none-nosticky-seed21"
    assert name(forward_hidden=128, ppo=dict(ent_coef=0.001)) == name()  # the budget's own values are no variant


def test_the_command_lines_flags_reach_the_config():
    given = "--game breakout --reward disagreement --no-sticky --forward-hidden 32 --reward-norm rollout_std --ent-coef 0.003"
    config = _config_from_flags(given, "course")
    assert (config.forward_hidden, config.ppo_config().reward_norm, config.ppo_config().ent_coef) == (32, "rollout_std", 0.003)
    assert config.ppo_config().n_envs == 16  # the budget's PPO settings kept beside the flags'
    with pytest.raises(SystemExit):
        _minatar_parser().parse_args("--game breakout --reward disagreement --reward-norm max".split())


def _run(reward, seed, final, game="breakout", **settings):
    config = MinAtarConfig.for_budget("course", game=game, reward=reward, sticky=False, seed=seed, **settings)
    rows = [{"steps": minatar.GRID_STEPS, "episodes": 4, "extrinsic_return": final}]
    return Run(config.run_name, config, rows, {})


def test_the_tuning_takes_each_settings_best_value_on_the_tuning_seeds_ties_to_the_grids():
    runs = []
    for seed in (11, 12):
        for game in minatar.SCALE_GAMES:
            runs.append(_run("disagreement", seed, 10.0, game))
            runs.append(_run("disagreement", seed, 12.0 + seed, game, reward_lr=3e-3))  # the best learning rate
            runs.append(_run("disagreement", seed, 5.0, game, reward_lr=3e-4))
            runs.append(_run("disagreement", seed, 10.0, game, ppo=dict(reward_norm="rollout_std")))  # a tie
            runs.append(_run("disagreement", seed, 9.0, game, ppo=dict(reward_norm="none")))
            runs.append(_run("disagreement", seed, 9.0, game, ppo=dict(ent_coef=0.003)))
            runs.append(_run("disagreement", seed, 11.0, game, ppo=dict(ent_coef=0.01)))
    assert causes.tuned_settings(runs, "disagreement") == {"reward_lr": 3e-3, "reward_norm": "running_std", "ent_coef": 0.01}
    with pytest.raises(ValueError, match="make minatar-causes-results"):
        causes.tuned_settings(runs[1:], "disagreement")
    fresh = [_run("disagreement", 21, 99.0, game, ppo=dict(reward_norm="none")) for game in minatar.SCALE_GAMES]
    assert causes.tuned_settings(runs + fresh, "disagreement")["reward_norm"] == "running_std"  # tuning seeds alone


def _interval(low, high):
    return statistics.Interval((low + high) / 2, low, high)


def _fit(loss=(-1, -0.5), ratio=(-0.5, -0.1), lead=(0.5, 2.0), game="breakout", pe_loss=None):
    found = {f"{game} {r}: forward loss, wide - narrow": _interval(*loss) for r in minatar.COMPARED_REWARDS}
    if pe_loss is not None:
        found[f"{game} prediction_error: forward loss, wide - narrow"] = _interval(*pe_loss)
    found[f"{game}: PE scoring ratio, wide - narrow"] = _interval(*ratio)
    found[f"{game}: D - PE score, wide - narrow"] = _interval(*lead)
    return found


def test_h1s_verdict_follows_the_rule_written_before_its_runs():
    measured = {"breakout: PE ratio - D ratio": _interval(0.1, 0.5)}
    assert causes.h1_verdict(measured, _fit(), "breakout") == "supported"
    assert causes.h1_verdict(measured, _fit(loss=(-0.1, 0.3)), "breakout") == "open"  # the fit did not change: no test
    assert causes.h1_verdict(measured, _fit(pe_loss=(-0.1, 0.3)), "breakout") == "open"  # one arm's fit did not
    assert causes.h1_verdict(measured, _fit(ratio=(0.1, 0.4)), "breakout") == "refuted"  # PE's ratio rose
    assert causes.h1_verdict(measured, _fit(lead=(-2.0, -0.5)), "breakout") == "refuted"  # D fell further behind
    assert causes.h1_verdict(measured, _fit(lead=(-0.5, 1.0)), "breakout") == "open"
    assert causes.h1_verdict({"breakout: PE ratio - D ratio": _interval(-0.1, 0.5)}, _fit(), "breakout") == "open"


def test_h2s_verdict_is_refuted_below_0_supported_above_minus_the_margin():
    assert causes.h2_verdict(_interval(-3.0, -0.5), margin=1.0) == "refuted"
    assert causes.h2_verdict(_interval(-0.8, 2.0), margin=1.0) == "supported"
    assert causes.h2_verdict(_interval(-1.5, 2.0), margin=1.0) == "open"
    assert causes.h2_verdict(_interval(-0.8, -0.1), margin=1.0) == "refuted"  # within the margin, but below 0
    # the margin: a tenth of the better tuned arm's lead over a random agent
    assert causes.h2_margin(2.0, {"disagreement": [10.0, 12.0], "prediction_error": [14.0, 16.0]}) == pytest.approx(1.3)


def test_the_tuned_arms_are_each_rewards_own_choice_on_the_fresh_seeds():
    tuned = {
        "disagreement": {"reward_lr": 3e-3, "reward_norm": "running_std", "ent_coef": 0.001},
        "prediction_error": {"reward_lr": 1e-3, "reward_norm": "none", "ent_coef": 0.001},
    }
    assert causes.tuned_parts(tuned["disagreement"]) == {"rewardlr": 3e-3}  # the grid's values name no part
    runs = []
    for game in minatar.SCALE_GAMES:
        for seed in minatar.CAUSES_SEEDS:
            runs.append(_run("disagreement", seed, 1.0, game))  # the grid's settings: not the tuned arm
            runs.append(_run("disagreement", seed, 10.0 + seed % 2, game, reward_lr=3e-3))
            runs.append(_run("prediction_error", seed, 50.0, game))
            runs.append(_run("prediction_error", seed, 12.0, game, ppo=dict(reward_norm="none")))
        runs.append(_run("prediction_error", 11, 99.0, game, ppo=dict(reward_norm="none")))  # a tuning seed
    found = causes.tuned_claims(runs, tuned, random_scores={game: 2.0 for game in minatar.SCALE_GAMES})
    gap = found["breakout: tuned D - PE score"]
    assert gap.estimate == pytest.approx(10.6 - 12.0) and gap.high < 0  # seeds 21-25: 11, 10, 11, 10, 11
    assert found["breakout: margin"] == pytest.approx(0.1 * (12.0 - 2.0))
    with pytest.raises(ValueError, match="make minatar-causes-results"):  # a tuned run missing
        causes.tuned_claims(runs[:1] + runs[2:], tuned, random_scores={game: 2.0 for game in minatar.SCALE_GAMES})


def test_h3s_verdict_follows_the_rule_written_before_its_runs():
    def found(lower, falls, fewer):
        return {
            "breakout: D SNR - PE SNR": _interval(*lower),
            "breakout: D SNR, last - first window": _interval(*falls),
            "breakout: D - PE distinct states a rollout": _interval(*fewer),
        }

    below, above, across = (-2, -1), (1, 2), (-1, 1)
    assert causes.h3_verdict(found(below, below, below), "breakout") == "supported"
    assert causes.h3_verdict(found(above, below, below), "breakout") == "refuted"
    assert causes.h3_verdict(found(below, above, below), "breakout") == "refuted"
    assert causes.h3_verdict(found(below, below, across), "breakout") == "open"
    assert causes.h3_verdict(found(across, below, below), "breakout") == "open"


def test_states_are_counted_where_asked():
    from minilib.envs.minatar import make_minatar
    from minilib.envs.vector import make_vector_env

    envs = make_vector_env(lambda: make_minatar("breakout", 0.0), 4)
    config = ppo.PPOConfig.for_budget("quick", n_envs=4, n_steps=16, n_minibatches=2, total_steps=64)
    assert "states_seen" not in ppo.PPOTrainer(envs, config).run_update()  # off unless asked (an ALE frame is no state)
    trainer = ppo.PPOTrainer(envs, dataclasses.replace(config, count_states=True))
    assert trainer.run_update()["states_seen"] > 0


def test_the_tuned_arms_grid_runs_what_the_committed_tuning_chose():
    tuning = causes.causes_runs(seeds=minatar.CAUSES_TUNING_SEEDS)
    chosen = {reward: causes.tuned_settings(tuning, reward) for reward in minatar.COMPARED_REWARDS}
    assert chosen == minatar.TUNED_SETTINGS, f"minatar.TUNED_SETTINGS is stale: the tuning runs choose {chosen}"
