import json

import numpy as np
import pytest
import torch

from minilib import explorers
from minilib.__main__ import main
from minilib.experiments import tabletop
from minilib.experiments.finished import Run
from minilib.experiments.results import load_runs
from minilib.experiments.settings import plain, same_settings


def test_bad_tabletop_configs_name_the_valid_choices():
    with pytest.raises(ValueError, match="choose one of differentiable, differentiable_exact, reinforce_curiosity"):
        tabletop.TabletopConfig.for_budget("quick", method="dqn")
    with pytest.raises(ValueError, match="choose one of 2d, 3d"):
        tabletop.TabletopConfig.for_budget("quick", table="4d")
    with pytest.raises(ValueError, match="multiple of log_every"):
        tabletop.TabletopConfig.for_budget("quick", samples=50)
    with pytest.raises(ValueError, match="policy_steps and model_steps must be at least 1, got 0"):
        tabletop.TabletopConfig.for_budget("quick", policy_steps=0)


def test_every_method_takes_its_tuned_policy_steps_a_round_unless_told():
    steps_taken, expected = {}, {}
    for method, policy_steps in (
        ("differentiable", None),
        ("reinforce_curiosity", None),
        ("reinforce_curiosity", 3),
        ("differentiable_exact", 1),
    ):
        run = tabletop.TabletopRun(  # two rounds of the four tables
            tabletop.TabletopConfig.for_budget("quick", method=method, policy_steps=policy_steps, samples=8, log_every=8)
        )
        run.train(progress=False)
        first_weight = next(run.explorer.policy.parameters())
        steps_taken[method, policy_steps] = int(run.explorer.policy_optimiser.state[first_weight]["step"])
        expected[method, policy_steps] = (policy_steps or tabletop.POLICY_STEPS[method]) * 8 // run.config.n_envs
    assert steps_taken == expected
    assert set(tabletop.POLICY_STEPS) == set(tabletop.METHODS) and all(
        tabletop.POLICY_STEPS[m] in tabletop.POLICY_STEPS_GRID for m in tabletop.METHODS if m != "random"
    )


def test_every_learning_method_gets_the_same_entropy_bonus_and_the_bonus_spreads_a_policy():
    configs = {
        m: tabletop.TabletopConfig.for_budget("quick", method=m, entropy_coef=0.3)
        for m in tabletop.METHODS
        if m not in ("random", "reinforce_plain")  # the plain REINFORCE has no bonus by its definition
    }
    first_images = np.zeros((4, 4, 32, 32), np.uint8)
    made = {m: tabletop.make_explorer(config, first_images, 2 * 4 * 32 * 32) for m, config in configs.items()}
    assert {type(e).__name__ for e in made.values()} == {"DifferentiableDisagreement", "Reinforce"}
    assert {m: e.entropy_coef for m, e in made.items()} == dict.fromkeys(made, 0.3)
    explorer = made["reinforce_curiosity"]
    obs = explorer.scaled(np.random.default_rng(0).integers(0, 256, (4, 4, 32, 32), dtype=np.uint8))
    with torch.no_grad():  # a peaked policy (a fresh one can be so near uniform that Adam's first steps overshoot)
        for weight in explorer.policy.parameters():
            weight.mul_(3)
    entropy = lambda: explorers.normalised_entropy(explorer.policy(obs)).item()
    before = entropy()
    for _ in range(5):  # no reward at all: only the bonus moves the policy, towards uniform actions
        explorer.policy_update(torch.zeros(()), explorer.policy(obs), "bonus alone")
    assert entropy() > before


@pytest.mark.parametrize("method", tabletop.METHODS)
def test_every_method_logs_interaction_rates_that_add_up_to_its_interactions(method):
    config = tabletop.TabletopConfig.for_budget("quick", method=method, samples=8, log_every=4)  # a round a row
    run = tabletop.TabletopRun(config)
    rows = run.train(progress=False)
    assert [r["samples"] for r in rows] == [4, 8]
    assert all(0.0 <= r["interaction_rate"] <= 1.0 for r in rows)
    assert rows[-1]["interactions"] == round(sum(r["interaction_rate"] for r in rows) * config.log_every)
    if method != "random":
        assert np.isfinite(rows[-1]["model_loss"]) and run.explorer.buffer.size == 8
    rate = tabletop.evaluate(run, steps=20, reset_every=10)
    assert 0.0 <= rate <= 1.0


def test_the_policy_is_kept_for_the_held_out_test_after_its_samples():
    # the keeping is the run's, whatever its method: REINFORCE's policy is the quickest to train
    learning = dict(method="reinforce_curiosity", log_every=40)
    config = tabletop.TabletopConfig.for_budget("quick", samples=80, evaluate_after=40, **learning)
    run = tabletop.TabletopRun(config)
    run.train(progress=False)
    assert run.kept_at == 40 and run.summary()["evaluated_after_samples"] == 40
    # reshape, not parameters_to_vector's view: the rotated nets keep their kernels channels-last
    kept, last = (torch.cat([p.reshape(-1) for p in policy.parameters()]) for policy in (run.kept_policy, run.explorer.policy))
    assert run.kept_policy is not run.explorer.policy and not torch.equal(kept, last)  # the copy stopped learning
    never = tabletop.TabletopRun(tabletop.TabletopConfig.for_budget("quick", samples=40, evaluate_after=10**6, **learning))
    never.train(progress=False)
    assert never.kept_at is None and never.summary()["reached_evaluate_after"] is False


def test_a_tabletop_run_resumed_from_its_checkpoint_continues_its_rows(tmp_path, capsys):
    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    run = ["tabletop", "--table", "2d", "--method", "reinforce_curiosity"]
    main([*dirs, *run, "--samples", "80"])
    results = main([*dirs, *run, "--samples", "160"])  # loads the checkpoint of the first and extends it
    rows = results.rows()
    assert results.csv.name == f"2d-reinforce_curiosity-{tabletop.POLICY_STEPS['reinforce_curiosity']}steps-seed0.csv"
    assert [int(r["samples"]) for r in rows] == [40, 80, 120, 160]
    assert [int(r["interactions"]) for r in rows] == sorted(int(r["interactions"]) for r in rows)
    manifest = json.loads(results.manifest.read_text())
    assert [session["from_row"] for session in manifest["sessions"]] == [0, 2] and manifest["status"] == "complete"
    assert manifest["samples"] == 160 and 0.0 <= manifest["held_out_rate"] <= 1.0
    with pytest.raises(SystemExit):
        main([*dirs, "tabletop", "--table", "4d", "--method", "random"])
    assert "invalid choice: '4d' (choose from '2d', '3d')" in capsys.readouterr().err
    tuned = tabletop.POLICY_STEPS["reinforce_curiosity"]
    other = next(n for n in tabletop.POLICY_STEPS_GRID if n != tuned)
    reused = main([*dirs, *run, "--samples", "40", "--policy-steps", str(other)])  # other steps: a run of its own
    assert reused.csv.name == f"2d-reinforce_curiosity-{other}steps-seed0.csv" and len(reused.rows()) == 1
    loaded = load_runs("tabletop", "quick", tmp_path / "r", size=32, rotations=4)  # the quick budget's sizes
    assert sorted(run.config.policy_steps for run in loaded) == sorted([tuned, other])
    assert [len(run.rows) for run in loaded if run.config.policy_steps == tuned] == [4]
    assert load_runs("tabletop", "quick", tmp_path / "r", rotations=8) == []
    with pytest.raises(SystemExit):
        main([*dirs, *run, "--policy-steps", "0"])
    assert "--policy-steps: must be a whole number of at least 1, got '0'" in capsys.readouterr().err


def test_samples_to_reach_finds_the_first_row_at_the_rate():
    rows = [
        {"samples": 100, "interaction_rate": 0.1},
        {"samples": 200, "interaction_rate": 0.4},
        {"samples": 300, "interaction_rate": 0.3},
    ]
    assert tabletop.samples_to_reach(rows, 0.3) == 200.0
    assert tabletop.samples_to_reach(rows, 0.5) == np.inf  # never: infinitely late


def _rows(rates, block=40):
    return [
        {"samples": block * (i + 1), "interaction_rate": r, "interactions": round(block * sum(rates[: i + 1]))}
        for i, r in enumerate(rates)
    ]


def test_the_tuned_steps_are_those_of_the_highest_mean_rate_so_a_collapse_after_a_fast_start_loses():
    fast_then_collapsed, steady, slow = _rows([0.9, 0.0, 0.0, 0.0]), _rows([0.3, 0.6, 0.6, 0.6]), _rows([0.0, 0.1, 0.2, 0.3])
    assert tabletop.mean_interaction_rate(steady) == pytest.approx(0.525)
    curves = {1: slow, 4: steady, 16: fast_then_collapsed}
    runs = [
        Run("", tabletop.TabletopConfig.for_budget("course", method=m, policy_steps=steps, seed=seed), rows, {})
        for m in tabletop.STEPS_TUNED_METHODS
        for steps, rows in curves.items()
        for seed in (0, 1, 2)
    ]
    assert tabletop.best_policy_steps(runs) == dict.fromkeys(tabletop.STEPS_TUNED_METHODS, 4)
    missing = [
        run for run in runs if not run.matches(method="differentiable", policy_steps=4, seed=2)
    ]  # a method without a full sweep
    assert "differentiable" not in tabletop.best_policy_steps(missing)


def test_it_learns_the_policy_of_eq_2_moves_onto_the_pixels_where_the_members_disagree():
    from minilib import explorers
    from minilib.ensemble import ForwardEnsemble
    from minilib.nets import ActionMapForwardNet, RotatedFCNPolicy

    torch.manual_seed(0)
    obs_shape, rotations = (4, 32, 32), 2
    obs = np.full((1, *obs_shape), 120, np.uint8)
    obs[0, :, 10:16, 18:24] = 230  # a bright object: 36 of 1,024 pixels
    on_object = torch.zeros(2, rotations, 32, 32, dtype=torch.bool)
    on_object[..., 10:16, 18:24] = True
    member = lambda: ActionMapForwardNet(obs_shape, rotations, width=8, outputs=2)
    models = ForwardEnsemble(k=3, feat_dim=2, n_actions=on_object.numel(), member=member)
    x = torch.as_tensor(obs).float() / 255
    for k, net in enumerate(models.members):  # members agree (0) on the table and disagree (k - 1) on the object
        target = torch.where(on_object.flatten()[None, :, None], float(k - 1), 0.0).expand(1, -1, 2)
        optimiser = torch.optim.Adam(net.parameters(), lr=1e-2)
        for _ in range(150):
            optimiser.zero_grad()
            ((net.outcome_map(x) - target) ** 2).mean().backward()
            optimiser.step()
    explorer = explorers.DifferentiableDisagreement(
        RotatedFCNPolicy(obs_shape, rotations, width=8),
        models,
        explorers.image_change,
        lr_policy=3e-3,
        lr_model=0.0,
        policy_batch=1,
    )
    explorer.buffer.add(obs, np.zeros(1, np.int64), obs)
    share = lambda: torch.softmax(explorer.policy(x), -1)[0, on_object.flatten()].sum().item()
    before = share()
    for _ in range(100):
        explorer.policy_step()
    assert before < 0.1 and share() > 0.8, (before, share())


def test_the_plain_reinforce_is_one_policy_step_a_round_without_bonus_and_its_advantage_keeps_the_rewards_scale():
    plain = tabletop.TabletopConfig.for_budget("course", method="reinforce_plain")
    assert (plain.policy_steps, plain.entropy_coef, plain.lr_policy) == (1, 0.0, tabletop.LR_POLICY["reinforce_plain"])
    assert tabletop.TabletopConfig.for_budget("course", method="reinforce_curiosity").entropy_coef == tabletop.ENTROPY_COEF
    with pytest.raises(ValueError, match="reinforce_plain takes one policy step a round and no entropy bonus"):
        tabletop.TabletopConfig.for_budget("course", method="reinforce_plain", policy_steps=4)
    with pytest.raises(ValueError, match="reinforce_plain takes one policy step a round and no entropy bonus"):
        tabletop.TabletopConfig.for_budget("course", method="reinforce_plain", entropy_coef=0.1)
    first_images = np.zeros((4, 4, 32, 32), np.uint8)
    made = {
        m: tabletop.make_explorer(tabletop.TabletopConfig.for_budget("quick", method=m), first_images, 2 * 4 * 32 * 32)
        for m in ("reinforce_plain", "reinforce_curiosity")
    }
    assert (made["reinforce_plain"].baseline, made["reinforce_curiosity"].baseline) == ("mean", "mean_std")
    rewards = torch.tensor([0.0, 1.0, 2.0, 5.0])
    first = {m: explorer.advantage(rewards) for m, explorer in made.items()}
    assert torch.allclose(first["reinforce_plain"], rewards - rewards.mean(), atol=1e-3)  # the running mean alone
    assert first["reinforce_curiosity"].std().item() == pytest.approx(1.0, rel=0.2)  # standardised
    # a second batch ten times the first: the plain advantage keeps the rewards' scale, the standardised one does not
    second = {m: explorer.advantage(10 * rewards) for m, explorer in made.items()}
    assert second["reinforce_plain"].std().item() == pytest.approx(10 * rewards.std().item(), rel=1e-3)
    assert second["reinforce_curiosity"].std().item() < 2.0


def test_the_random_features_outcome_is_the_change_of_fixed_features_zero_without_change_and_seeded():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (4, 4, 32, 32), dtype=np.uint8)
    outcome = explorers.RandomFeatureChange(images, 8, seed=3)
    assert not any(p.requires_grad for p in outcome.encoder.parameters())
    assert torch.count_nonzero(outcome(images, images)) == 0  # nothing changed, nothing to predict
    changed = images.copy()
    changed[:, :, 10:16, 10:16] = 255
    change = outcome(images, changed)
    assert change.shape == (4, 8) and torch.all(change.abs().sum(1) > 0)
    again = explorers.RandomFeatureChange(images, 8, seed=3)
    assert torch.equal(again(images, changed), change)
    assert not torch.equal(explorers.RandomFeatureChange(images, 8, seed=4)(images, changed), change)


def test_a_run_of_the_random_features_setup_sees_a_noisy_camera_and_predicts_the_feature_change():
    flags = dict(zip(tabletop.setup_flags("random_features")[::2], tabletop.setup_flags("random_features")[1::2]))
    assert flags == {"--outcome": "random_features", "--camera-noise": f"{tabletop.CAMERA_NOISE:g}"}
    config = tabletop.TabletopConfig.for_budget(
        "quick", method="differentiable", samples=8, log_every=8, **tabletop.SETUPS["random_features"]
    )
    run = tabletop.TabletopRun(config)
    assert isinstance(run.explorer.outcome, explorers.RandomFeatureChange)
    assert {env.unwrapped.camera_noise for env in run.tables.envs} == {tabletop.CAMERA_NOISE}
    rows = run.train(progress=False)
    assert rows[-1]["samples"] == config.samples and np.isfinite(rows[-1]["model_loss"])
    assert run.config.run_name == "2d-differentiable-features-noise8-16steps-seed0"


def test_new_settings_leave_the_names_and_settings_of_the_runs_made_before_them_as_they_were():
    course = tabletop.TabletopConfig.for_budget("course", method="reinforce_curiosity", seed=3)
    assert course.run_name == "2d-reinforce_curiosity-4steps-seed3"
    made_before = {k: v for k, v in plain(course).items() if k not in ("outcome", "camera_noise", "camera_shift")}
    made_before.update(lr_policy=0.003, entropy_coef=0.1)  # as the manifests of those runs hold them
    assert same_settings(made_before, course)
    large = tabletop.TabletopConfig.for_budget(
        "course", method="reinforce_plain", lr_policy=0.01, **tabletop.SETUPS["large_actions"]
    )
    assert large.run_name == "2d-reinforce_plain-64px-r8-lr0.01-1steps-seed0"
    assert [r.name for r in tabletop.in_setup([Run("a", course, [], {}), Run("b", large, [], {})], "large_actions")] == ["b"]
    with pytest.raises(ValueError, match="unknown setup 'huge': choose one of course, random_features, large_actions"):
        tabletop.setup_settings("huge")


def test_the_setup_and_plain_claims_compare_with_the_course_setup_and_name_a_missing_run():
    def crossing_at(samples):  # rows of a 1,000-sample run that first reaches the rate at `samples` (None: never)
        rates = [0.6 if samples is not None and block >= samples else 0.1 for block in range(40, 1001, 40)]
        return _rows(rates)

    def runs_of(table, method, setup, reached):
        settings = {**tabletop.SETUPS[setup], "policy_steps": tabletop.setup_policy_steps(setup, method)}
        return [
            Run(
                "",
                tabletop.TabletopConfig.for_budget("course", table=table, method=method, seed=seed, **settings),
                crossing_at(at),
                {},
            )
            for seed, at in zip(tabletop.REPORTED_SEEDS, reached)
        ]

    even, slow, never = [200, 240, 160, 200, 200], [800, 920, 760, 840, 880], [None] * 5
    runs = [
        *runs_of("2d", "differentiable", "course", even),
        *runs_of("2d", "reinforce_curiosity", "course", even),
        *runs_of("2d", "differentiable", "random_features", [80, 120, 80, 80, 120]),
        *runs_of("2d", "reinforce_curiosity", "random_features", slow),
        *runs_of("2d", "differentiable", "large_actions", even),
        *runs_of("2d", "reinforce_curiosity", "large_actions", even),
    ]
    setups = {key: verdict for key, (_, verdict) in tabletop.setup_claims(runs).items()}
    one = tabletop.setup_claims([run for run in runs if run.config.size == 32], setups=("random_features",))
    assert {setup for setup, _ in one} == {"random_features"} and all(one[key][1] == setups[key] for key in one)
    with pytest.raises(ValueError, match="no large_actions run of reinforce_curiosity on the 2d table for seeds"):
        tabletop.setup_claims([run for run in runs if run.config.size == 32])
    with pytest.raises(ValueError, match="unknown new setup 'course': choose from random_features, large_actions"):
        tabletop.setup_claims(runs, setups=("course",))
    faster = f"the straight-through policy reaches {tabletop.RATE:.0%} in fewer samples than REINFORCE curiosity (x, vs 1)"
    widens = "the setup widens the gap: the ratio over the course setup's (x, vs 1)"
    assert setups["random_features", faster] == "supported" and setups["random_features", widens] == "supported"
    assert setups["large_actions", faster] == "undecided" and setups["large_actions", widens] == "undecided"
    assert setups["random_features", "... an order of magnitude fewer (the same ratio, vs 10)"] != "supported"
    with pytest.raises(ValueError, match="no course run of reinforce_plain on the 3d table for seeds .*make tabletop-results"):
        tabletop.plain_claims(runs)
    runs += runs_of("3d", "differentiable", "course", even) + runs_of("3d", "reinforce_curiosity", "course", even)
    runs += runs_of("3d", "reinforce_plain", "course", never) + runs_of("2d", "reinforce_plain", "course", never)
    plain = {key: verdict for key, (_, verdict) in tabletop.plain_claims(runs).items()}
    stronger = "the tuned REINFORCE curiosity is the stronger baseline: fewer samples than the plain one (x, vs 1)"
    assert plain["2d", stronger] == "supported"  # the plain one never got there: a bound, above 1
    with pytest.raises(ValueError, match="no large_actions run of random .*make tabletop-setups"):
        tabletop.samples_to_rate(runs, "2d", "random", "large_actions")


def test_the_tabletop_claims_compare_the_fresh_seeds_at_each_methods_tuned_steps():
    def runs_of(table, method, first_at, held_out):  # crossing the rate at `first_at` samples (None: never)
        rates = [0.6 if first_at is not None and block >= first_at else 0.02 for block in range(40, 1001, 40)]
        return [
            Run(
                "",
                tabletop.TabletopConfig.for_budget(
                    "course", table=table, method=method, seed=seed, policy_steps=tabletop.POLICY_STEPS[method]
                ),
                _rows(rates),
                {"held_out_rate": held_out + 0.01 * k},
            )
            for k, seed in enumerate(tabletop.REPORTED_SEEDS)
        ]

    runs = [
        run
        for table in ("3d", "2d")
        for method, first_at, held_out in (
            ("differentiable", 120, 0.9),
            ("reinforce_curiosity", 800, 0.02),
            ("differentiable_exact", 120, 0.9),
            ("random", None, 0.15),
        )
        for run in runs_of(table, method, first_at, held_out)
    ]
    verdicts = {key: verdict for key, (_, verdict) in tabletop.claims(runs).items()}
    faster = f"the differentiable policy reaches {tabletop.RATE:.0%} in fewer samples than REINFORCE curiosity (x, vs 1)"
    assert (
        verdicts["2d", faster] == "supported"
        and verdicts["3d", "... an order of magnitude fewer (the same ratio, vs 10)"] == "reversed"
    )
    assert verdicts["3d", "held out, REINFORCE curiosity touches less often than random (the paper's collapse)"] == "supported"
    assert verdicts["2d", "held out, the differentiable policy touches more often than random"] == "supported"
    exact = f"the exact expectation reaches {tabletop.RATE:.0%} in fewer samples than the straight-through estimate (x, vs 1)"
    assert verdicts["3d", exact] == "undecided"  # the same samples on every seed: a ratio of 1
    with pytest.raises(ValueError, match="no course run of random on the 3d table"):
        tabletop.claims([run for run in runs if not run.matches(method="random", table="3d")])
