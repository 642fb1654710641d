import numpy as np
import pytest
import torch

from minilib.envs.atari import EPISODE_CAP, STICKY_PROBABILITY, AtariVector, make_atari
from minilib.nets import DQN_2013_CONV, REFERENCE_CONV, ConvTrunk, random_feature_encoder


def test_observations_are_four_stacked_84x84_grey_frames():
    env = make_atari("Breakout")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    obs, *_ = env.step(1)
    assert obs.shape == (4, 84, 84)


@pytest.mark.parametrize("sticky, probability", [(True, STICKY_PROBABILITY), (False, 0.0)])
def test_sticky_actions_are_set_per_raw_frame_and_can_be_switched_off(sticky, probability):
    env = make_atari("pong", sticky=sticky)
    ale = env.unwrapped.ale
    assert ale.getFloat("repeat_action_probability") == pytest.approx(probability)
    assert env.unwrapped._frameskip == 1  # stickiness applies to every emulator frame; the skip is the wrapper's


def _measured_stickiness(sticky: bool, trials: int = 600) -> float:
    """Share of raw frames on which the emulator repeated the previous action instead of the new one.

    After 8 frames of LEFT, ask for RIGHT once; a non-sticky copy of the emulator, restored to the same
    state, shows what RIGHT and what LEFT would each have done, and the sticky one tells which happened.
    """
    env, reference = make_atari("Breakout", sticky=sticky).unwrapped, make_atari("Breakout", sticky=False).unwrapped
    env.reset(seed=0)
    reference.reset(seed=0)
    ale, copy = env.ale, reference.ale
    _, fire, right, left = ale.getMinimalActionSet()
    ale.act(fire)
    repeated = decided = 0
    for _ in range(trials):
        for _ in range(8):
            ale.act(left)
        state = ale.cloneState()
        outcomes = {}
        for action in (right, left):
            copy.restoreState(state)
            copy.act(action)
            outcomes[action] = copy.getRAM().copy()
        ale.act(right)
        if not np.array_equal(outcomes[right], outcomes[left]):
            decided += 1
            repeated += np.array_equal(ale.getRAM(), outcomes[left])
        for _ in range(8):
            ale.act(right)
        if ale.game_over():
            ale.reset_game()
    return repeated / decided


def test_the_measured_stickiness_rate_is_a_quarter_of_raw_frames_and_zero_when_off():
    assert abs(_measured_stickiness(True) - STICKY_PROBABILITY) < 0.06  # 3 standard errors at 600 frames
    assert _measured_stickiness(False) == 0.0


def _replay_difference(game, sticky, n_steps=150, seeds=(0, 1), noop_starts=False):
    # two plays of one random action sequence from two reset seeds: the mean absolute difference of their newest frames
    actions = np.random.default_rng(0).integers(make_atari(game).action_space.n, size=n_steps)
    plays = []
    for seed in seeds:
        env = make_atari(game, sticky=sticky, episode_cap=n_steps + 1, noop_starts=noop_starts)
        env.reset(seed=seed)
        plays.append(np.stack([env.step(int(a))[0][-1] for a in actions]).astype(np.int16))
    return np.abs(plays[0] - plays[1]).mean(axis=(1, 2))


def test_without_sticky_actions_or_no_op_starts_the_same_actions_replay_the_same_game_and_with_either_they_do_not():
    assert (_replay_difference("Breakout", sticky=False) == 0).all()
    assert _replay_difference("Breakout", sticky=True).max() > 0
    assert _replay_difference("Freeway", sticky=False, noop_starts=True).max() > 0


def test_a_random_agent_scores_one_whole_episode_in_every_env():
    from minilib.experiments.atari import random_agent_returns

    scores = random_agent_returns("Breakout", n_episodes=4)
    assert scores.shape == (4,) and np.isfinite(scores).all() and (scores >= 0).all()


def test_episodes_are_capped_in_agent_steps():
    assert EPISODE_CAP == 4500
    env = make_atari("Pong", episode_cap=5)
    env.reset(seed=0)
    outcomes = [env.step(0)[3] for _ in range(5)]
    assert outcomes == [False] * 4 + [True]


def test_unknown_games_name_some_known_ones():
    with pytest.raises(ValueError, match="unknown Atari game 'Breakfast'.*Breakout"):
        make_atari("Breakfast")


def test_the_feature_cnn_matches_the_reference_layer_by_layer():
    trunk = ConvTrunk((4, 84, 84), 512, REFERENCE_CONV)
    convs = [m for m in trunk.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size[0], c.stride[0]) for c in convs] == [(32, 8, 4), (64, 4, 2), (64, 3, 1)]
    assert tuple(trunk.linear.weight.shape) == (512, 64 * 7 * 7)
    expected = (32 * 4 * 8 * 8 + 32) + (64 * 32 * 4 * 4 + 64) + (64 * 64 * 3 * 3 + 64) + (64 * 7 * 7 * 512 + 512)
    assert sum(p.numel() for p in trunk.parameters()) == expected == 1_684_128
    assert trunk(torch.zeros(2, 4, 84, 84)).shape == (2, 512)
    assert all(
        isinstance(m, torch.nn.LeakyReLU) and m.negative_slope == 0.2 for m in trunk.convs if isinstance(m, torch.nn.LeakyReLU)
    )


def test_the_random_feature_cnn_is_initialised_as_the_references_tf1_layers():
    torch.manual_seed(0)
    encoder = random_feature_encoder((4, 84, 84), 512, torch.full((4, 84, 84), 50.0), 5.0)
    convs = [m for m in encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    for conv in convs:  # Glorot-uniform: U(-b, b), b = sqrt(6 / (fan_in + fan_out)), variance b^2 / 3
        fan_in, fan_out = conv.in_channels * conv.kernel_size[0] ** 2, conv.out_channels * conv.kernel_size[0] ** 2
        bound = (6 / (fan_in + fan_out)) ** 0.5
        assert conv.weight.abs().max() <= bound and conv.weight.var().item() == pytest.approx(bound**2 / 3, rel=0.05)
    linear = encoder[1].linear  # normc(1.0): every output unit's weights a unit vector
    torch.testing.assert_close(linear.weight.norm(dim=1), torch.ones(512))
    assert all(torch.count_nonzero(layer.bias) == 0 for layer in [*convs, linear])
    assert not any(p.requires_grad for p in encoder.parameters())
    # with zero biases the features of the mean observation are 0 (up to rounding): no constant part dwarfs what
    # tells inputs apart
    assert encoder(torch.full((1, 4, 84, 84), 50.0)).abs().max() < 1e-6
    assert encoder(torch.randint(0, 256, (2, 4, 84, 84), dtype=torch.uint8)).abs().mean() > 0.1


def test_the_cli_runs_an_atari_agent_on_intrinsic_reward_alone(tmp_path):
    import json

    from minilib.__main__ import main

    results = main(
        [
            "--budget",
            "quick",
            "--results-dir",
            str(tmp_path / "r"),
            "--checkpoints-dir",
            str(tmp_path / "c"),
            "atari",
            "--game",
            "Breakout",
            "--reward",
            "disagreement",
            "--no-sticky",
            "--frames",
            "4096",
        ]
    )
    rows = results.rows()
    assert results.csv.name == "breakout-disagreement-nosticky-seed0.csv"
    assert [int(r["frames"]) for r in rows] == [2048, 4096]
    assert float(rows[-1]["intrinsic_reward"]) > 0
    manifest = json.loads(results.manifest.read_text())
    assert manifest["status"] == "complete" and manifest["config"]["sticky"] is False and manifest["budget"] == "quick"
    assert manifest["config"]["ppo"] == {"conv": [list(layer) for layer in DQN_2013_CONV]} and results.checkpoint.exists()


def test_an_atari_run_resumed_from_its_checkpoint_continues_its_rows_in_new_episodes(tmp_path):
    import json

    from minilib.__main__ import main

    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    run = ["atari", "--game", "Pong", "--reward", "prediction_error"]
    main([*dirs, *run, "--frames", "2048"])
    results = main([*dirs, *run, "--frames", "6144"])  # loads the checkpoint of the first and extends it
    assert [int(r["update"]) for r in results.rows()] == [1, 2, 3]
    assert [int(r["frames"]) for r in results.rows()] == [2048, 4096, 6144]
    assert all(np.isfinite(float(r["intrinsic_reward"])) for r in results.rows())
    manifest = json.loads(results.manifest.read_text())
    assert [session["from_row"] for session in manifest["sessions"]] == [0, 1]
    assert manifest["git_commit"] == manifest["sessions"][0]["git_commit"] and manifest["status"] == "complete"


def test_the_threaded_vector_env_gives_make_atari_pixels_after_the_first_stack():
    # no-op starts off: the two draw their numbers of no-ops from generators of their own
    vector = AtariVector("Breakout", 1, sticky=False, noop_starts=False)
    single = make_atari("Breakout", sticky=False, noop_starts=False)
    vector.reset(seed=0)
    single.reset(seed=0)
    rng = np.random.default_rng(0)
    for step in range(40):
        action = int(rng.integers(4))
        v_obs, v_reward, *_ = vector.step(np.array([action]))
        s_obs, s_reward, *_ = single.step(action)
        assert v_reward[0] == s_reward
        if step >= 2:  # the stack holds only frames seen after the reset from here on
            np.testing.assert_array_equal(v_obs[0], s_obs)


def test_the_threaded_vector_env_caps_episodes_resets_in_the_same_step_and_pickles_its_settings():
    import pickle

    envs = AtariVector("Pong", 2, sticky=True, episode_cap=50, threads=1)
    envs.reset(seed=0)
    for step in range(50):
        obs, _, terminated, truncated, info = envs.step(np.zeros(2, dtype=np.int64))
    assert truncated.all() and not terminated.any() and info["final_obs"].shape == (2, 4, 84, 84)
    assert (obs[:, :3] == 0).all()  # the new episode's stack starts black
    loaded = pickle.loads(pickle.dumps(envs))
    assert loaded.settings == ("Pong", 2, True, 50, True, 1) and loaded.reset(seed=1)[0].shape == (2, 4, 84, 84)


def test_how_many_threads_step_the_vector_env_changes_no_pixel_or_reward():
    runs = []
    for threads in (1, 2):
        envs = AtariVector("Breakout", 3, sticky=True, threads=threads)
        observed = [envs.reset(seed=5)[0]]
        actions = np.random.default_rng(0).integers(envs.single_action_space.n, size=(40, 3))
        for action in actions:
            obs, reward, *_ = envs.step(action)
            observed += [obs, reward]
        runs.append(observed)
    assert all(np.array_equal(a, b) for a, b in zip(*runs))


def test_bad_cli_arguments_name_the_valid_choices(tmp_path, capsys):
    from minilib.__main__ import main

    for argv, message in (
        (["atari", "--game", "Breakfast", "--reward", "icm"], "unknown Atari game 'Breakfast'"),
        (["noisy_tv", "--reward", "icm", "--steps", "100"], "less than one rollout"),
    ):
        with pytest.raises(SystemExit) as stop:
            main(["--budget", "quick", "--results-dir", str(tmp_path), *argv])
        assert stop.value.code == 2 and message in capsys.readouterr().err


def test_running_a_finished_run_again_changes_nothing(tmp_path):
    from minilib.__main__ import main

    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    run = ["atari", "--game", "Pong", "--reward", "disagreement", "--frames", "2048"]
    results = main([*dirs, *run])
    before = (results.csv.read_text(), results.manifest.read_text())
    main([*dirs, *run])
    assert (results.csv.read_text(), results.manifest.read_text()) == before


def test_cli_results_are_told_apart_by_game_and_by_the_differentiable_term(tmp_path):
    from minilib.__main__ import main
    from minilib.experiments.results import load_runs

    dirs = ["--budget", "quick", "--results-dir", str(tmp_path / "r"), "--checkpoints-dir", str(tmp_path / "c")]
    for extra in ([], ["--differentiable-coef", "1"]):
        main([*dirs, "atari", "--game", "Pong", "--reward", "disagreement", "--frames", "2048", *extra])
    (plain,), (differentiable,) = (
        load_runs("atari", "quick", tmp_path / "r", differentiable_coef=coef) for coef in (0.0, 1.0)
    )
    assert (plain.config.game, plain.config.reward, plain.config.sticky, plain.config.seed) == (
        "Pong",
        "disagreement",
        True,
        0,
    )
    assert plain.name != differentiable.name and differentiable.config.differentiable_coef == 1.0
    assert "differentiable_disagreement" in differentiable.rows[0] and "differentiable_disagreement" not in plain.rows[0]
    assert isinstance(plain.rows[-1]["frames"], int) and isinstance(plain.rows[-1]["policy_loss"], float)  # typed rows
    assert load_runs("atari", "quick", tmp_path / "r", game=("Breakout",)) == []


def test_ppo_settings_given_to_an_atari_budget_keep_its_policy_cnn():
    from minilib.experiments.atari import AtariConfig

    assert AtariConfig.for_budget("course", game="Breakout", ppo=dict(bf16=True)).ppo == {"conv": DQN_2013_CONV, "bf16": True}


def test_without_sticky_actions_episodes_start_with_up_to_30_seeded_no_ops_and_with_them_none():
    # the authors' NoopResetEnv(noop_max=30) where sticky actions are off: starts differ between seeds and repeat for
    # one seed; with sticky actions (and with noop_starts=False, the runs made before) every start is the same
    def starts(sticky, noop_starts=True, seeds=(1, 2, 3, 4, 5, 6)):
        envs = AtariVector("Freeway", len(seeds), sticky=sticky, noop_starts=noop_starts)
        obs, _ = envs.reset(seed=list(seeds))
        single = make_atari("Freeway", sticky=sticky, noop_starts=noop_starts)
        return {o.tobytes() for o in obs}, {single.reset(seed=s)[0].tobytes() for s in seeds}, obs

    vector, single, obs = starts(sticky=False)
    assert len(vector) >= 4 and len(single) >= 4
    assert np.array_equal(starts(sticky=False)[2], obs)
    assert all(len(found) == 1 for found in starts(sticky=True)[:2])
    assert all(len(found) == 1 for found in starts(sticky=False, noop_starts=False)[:2])


def test_the_atari_experiment_starts_its_sticky_off_episodes_with_no_ops_and_old_runs_read_back_without():
    from minilib.experiments import settings
    from minilib.experiments.atari import AtariConfig, AtariRun

    run = AtariRun(AtariConfig.for_budget("quick", game="Freeway", reward="prediction_error", sticky=False))
    assert run.trainer.envs.settings[4] is True  # noop_starts
    assert len({o.tobytes() for o in run.trainer.obs}) > 1  # the trainer's envs start apart
    made = settings.plain(run.config)
    del made["noop_starts"]
    assert settings.rebuilt(AtariConfig, made).noop_starts is False


def test_a_game_named_any_way_ale_knows_is_one_run_in_one_folder():
    """`ALE/Breakout-v5` would otherwise name a run inside a folder `ale/`, and `breakout` after `Breakout` would be
    refused as other settings: the name is made ALE's own once, in the config."""
    from minilib.experiments.atari import AtariConfig
    from minilib.experiments.settings import plain, same_settings

    configs = [AtariConfig.for_budget("quick", game=name) for name in ("Breakout", "breakout", "ALE/Breakout-v5")]
    assert {config.game for config in configs} == {"Breakout"}
    assert {config.run_name for config in configs} == {"breakout-disagreement-sticky-seed0"}
    assert all(same_settings(plain(configs[0]), config) for config in configs)
