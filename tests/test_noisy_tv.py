import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from minilib.__main__ import main
from minilib.envs.noisy_tv_maze import ACTIONS, AGENT, REMOTE, NoisyTVMaze
from minilib.experiments import noisy_tv
from minilib.experiments.finished import Run

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def maze():
    return NoisyTVMaze(tv=True)


def test_the_remote_changes_the_tv_only_where_it_is_seen(maze):
    maze.reset(seed=0)
    tv_cell = maze.tv_room_cells()[0]
    before = maze.place(tv_cell, channel=0)
    after, *_ = maze.step(REMOTE)
    assert np.array_equal(before[0, :, :16], after[0, :, :16])  # the maze view is unchanged
    assert not np.array_equal(before[0, :, 16:], after[0, :, 16:]) and after[0, :, 16:].any()
    outside = maze.place((14, 12))
    assert not outside[0, :, 16:].any()  # the screen is out of view outside the TV room


def test_without_tv_the_remote_does_nothing_and_the_screen_is_dark():
    maze = NoisyTVMaze(tv=False)
    maze.reset(seed=0)
    before = maze.place(maze.tv_room_cells()[0])
    after, reward, terminated, truncated, info = maze.step(REMOTE)
    assert np.array_equal(before, after) and not after[0, :, 16:].any() and info["pressed_remote"]


def test_one_channel_makes_the_tv_deterministic():
    maze = NoisyTVMaze(tv=True, n_channels=1)
    maze.reset(seed=0)
    first = maze.place(maze.tv_room_cells()[0])
    assert all(np.array_equal(first, maze.step(REMOTE)[0]) for _ in range(5))


def test_walls_block_the_goal_pays_one_and_ends_and_the_cap_truncates():
    maze = NoisyTVMaze(max_steps=3)
    maze.reset(seed=0)
    maze.place((1, 1))
    obs, *_ = maze.step(ACTIONS.index("up"))  # into the outer wall
    assert obs[0, 1, 1] == AGENT
    maze.place((14, 13))
    _, reward, terminated, truncated, info = maze.step(ACTIONS.index("right"))
    assert reward == 1.0 and terminated and not truncated and info["reached_goal"]
    maze.reset(seed=1)
    maze.place((1, 1))
    for _ in range(3):
        _, reward, terminated, truncated, _ = maze.step(ACTIONS.index("left"))
    assert truncated and not terminated and reward == 0.0
    with pytest.raises(ValueError, match="is a wall"):
        maze.place((0, 0))


def test_starts_are_random_over_the_whole_maze_but_never_the_goal(maze):
    starts = {tuple(maze.reset(seed=s)[1]["cell"]) for s in range(2000)}
    assert len(starts) > 0.9 * len(maze.start_cells) and maze.goal not in starts


def test_bad_arguments_name_the_valid_choices():
    with pytest.raises(ValueError, match=r"n_channels must lie in \[1, 5000\]"):
        NoisyTVMaze(n_channels=0)
    with pytest.raises(ValueError, match="5 actions"):
        NoisyTVMaze().step(7)
    with pytest.raises(ValueError, match="unknown reward 'novelty'"):
        noisy_tv.NoisyTVConfig(reward="novelty")


def test_probes_press_in_view_and_move_elsewhere():
    probes = noisy_tv.probe_transitions(n=32)
    obs, act, next_obs = probes["press"]
    assert (act == REMOTE).all() and obs[:, 0, :, 16:].any(axis=(1, 2)).all()
    obs, act, next_obs = probes["move"]
    assert (act < 4).all() and not obs[:, 0, :, 16:].any()


def test_maze_stats_count_presses_episodes_and_visits():
    env = noisy_tv.make_maze(tv=True, max_steps=5, n_channels=None)
    env.reset(seed=0)
    for _ in range(5):
        env.step(REMOTE)
    steps, presses, _, episodes, successes = env.counters()
    assert (steps, presses, episodes, successes) == (5, 5, 1, 0) and env.visits.sum() == 5


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


DETERMINISTIC = [
    "update",
    "steps",
    "episodes",
    "success_rate",
    "remote_share",
    "intrinsic_reward",
    "policy_loss",
    "press_over_move",
]


def test_the_cli_resumes_an_interrupted_run_without_losing_or_repeating_rows(tmp_path):
    def argv(folder):
        return [
            "--budget",
            "quick",
            "--results-dir",
            str(folder / "results"),
            "--checkpoints-dir",
            str(folder / "checkpoints"),
            "noisy_tv",
            "--reward",
            "prediction_error",
            "--steps",
            "5120",
        ]

    def command(folder):
        return [sys.executable, "-m", "minilib", *argv(folder)]

    main(argv(tmp_path / "whole"))  # unbroken, in this process: the other two are processes of their own
    whole = _rows(tmp_path / "whole" / "results" / "noisy_tv" / "quick" / "prediction_error-tv-seed0.csv")

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    interrupted = subprocess.Popen(
        command(tmp_path / "cut"), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    partial_csv = tmp_path / "cut" / "results" / "noisy_tv" / "quick" / "prediction_error-tv-seed0.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not partial_csv.exists() or len(_rows(partial_csv)) < 4):
        time.sleep(0.05)
    interrupted.kill()
    interrupted.wait()
    cut_at = len(_rows(partial_csv))
    assert 4 <= cut_at < len(whole), "the run was not interrupted part way"
    subprocess.run(command(tmp_path / "cut"), check=True, cwd=ROOT, env=env, capture_output=True)
    resumed = _rows(partial_csv)
    assert [r["update"] for r in resumed] == [str(u) for u in range(1, len(whole) + 1)]
    assert [{k: r[k] for k in DETERMINISTIC} for r in resumed] == [{k: r[k] for k in DETERMINISTIC} for r in whole]


def test_it_learns_a_noisier_tv_pulls_prediction_error_towards_the_remote():
    """On a random agent's stream, prediction error comes to pay far more for pressing the remote when the
    TV shows random digits than when it shows a single image (the mechanism of the trap)."""
    ends = {}
    for label, channels in (("quiet", 1), ("noisy", None)):
        config = noisy_tv.NoisyTVConfig(reward="prediction_error", n_channels=channels)
        _, ratios = noisy_tv.random_agent_probe(config, n_updates=100, every=50)
        ends[label] = ratios[-1]
    assert ends["noisy"] > 5 * ends["quiet"], ends


def test_the_notebooks_grid_runs_each_agent_for_the_steps_it_is_given():
    # notebook 02's live agents: shorter at the quick budget than the command line's runs
    given = noisy_tv.run_grid(("prediction_error",), (True, False), (0,), "quick", total_steps=1_024)
    assert sorted(given) == [("prediction_error", False, 0), ("prediction_error", True, 0)]
    assert all(run.rows[-1]["steps"] == 1_024 and run.config.total_steps == 1_024 for run in given.values())


def test_final_averages_the_last_updates_and_skips_nan():
    rows = [{"m": v} for v in (9.0, 1.0, float("nan"), 2.0, 3.0)]
    assert noisy_tv.final(rows, "m") == pytest.approx(2.0)


def test_load_runs_reads_complete_runs_only_with_their_configs_and_typed_rows(tmp_path):
    from minilib.experiments.files import RunRefused
    from minilib.experiments.results import load_runs

    folder = tmp_path / "noisy_tv" / "quick"
    folder.mkdir(parents=True)
    for name, status, seed in (("icm-tv-seed1", "complete", 1), ("icm-notv-seed0", "running", 0)):
        (folder / f"{name}.csv").write_text("update,success_rate,note\n1,0.5,\n")
        config = {"reward": "icm", "seed": seed, "tv": name.split("-")[1] == "tv", "budget": "quick"}
        (folder / f"{name}.json").write_text(json.dumps({"status": status, "config": config}))
    (run,) = load_runs("noisy_tv", "quick", tmp_path)
    assert run.name == "icm-tv-seed1" == run.config.run_name and run.config.total_steps == noisy_tv.NoisyTVConfig.total_steps
    assert run.rows == [{"update": 1, "success_rate": 0.5, "note": None}]
    assert load_runs("noisy_tv", "quick", tmp_path, seed=(0, 2)) == [] and load_runs("noisy_tv", results_dir=tmp_path) == []
    with pytest.raises(ValueError, match="noisy_tv configs have no field game"):
        load_runs("noisy_tv", "quick", tmp_path, game="breakout")
    (folder / "icm-tv-seed1.json").write_text(json.dumps({"status": "complete", "config": {"reward": "novelty"}}))
    with pytest.raises(RunRefused, match="icm-tv-seed1.json: its config is not one of NoisyTVConfig's"):
        load_runs("noisy_tv", "quick", tmp_path)


def test_a_larger_steps_extends_a_finished_run_and_other_changes_are_refused(tmp_path):
    from minilib.__main__ import main

    base = [
        "--budget",
        "quick",
        "--results-dir",
        str(tmp_path / "r"),
        "--checkpoints-dir",
        str(tmp_path / "c"),
        "noisy_tv",
        "--reward",
        "icm",
    ]
    first = main(base + ["--steps", "1024"])
    assert [r["update"] for r in first.rows()] == ["1", "2"]
    longer = main(base + ["--steps", "2048"])
    assert [r["update"] for r in longer.rows()] == ["1", "2", "3", "4"]
    assert longer.csv.parent.name == "quick"  # the budget is part of where a run lives: another budget, another run


def _ended_run(reward, tv, seed, remote_share, success_rate):
    config = noisy_tv.NoisyTVConfig.for_budget("quick", reward=reward, tv=tv, seed=seed)
    rows = [{"remote_share": remote_share, "success_rate": success_rate} for _ in range(noisy_tv.FINAL_UPDATES)]
    return Run(config.run_name, config, [{"remote_share": 1.0, "success_rate": 0.0}] + rows, {})


def test_the_noisy_tv_claims_are_end_of_training_differences_over_the_seeds_and_name_a_missing_run():
    wobble = (-0.02, 0.01, 0.0, 0.02, -0.01)  # seed to seed, so that every interval has a width
    trapped = {
        "prediction_error": (0.6, 0.5),
        "icm": (0.7, 0.4),
        "disagreement": (0.2, 0.9),
        "dropout_disagreement": (0.1, 0.9),
    }
    runs = [
        _ended_run(reward, tv, seed, (share if tv else 0.1) + w, (success if tv else 0.95) + w)
        for reward, (share, success) in {**trapped, "pred_error_variance": (0.2, 0.9)}.items()
        for tv in (True, False)
        for seed, w in zip(noisy_tv.REPORTED_SEEDS, wobble)
    ]
    verdicts = {name: verdict for name, (_, verdict) in noisy_tv.claims(runs).items()}
    assert verdicts["with the TV, prediction error presses the remote more than disagreement"] == "supported"
    assert verdicts["the TV raises prediction error's remote share more than disagreement's"] == "supported"
    assert verdicts["with the TV, disagreement reaches the goal more often than prediction error"] == "supported"
    assert verdicts["without the TV, the two reach the goal about as often (within 0.1)"] == "supported"
    assert verdicts["with the TV, dropout disagreement presses the remote more than the ensemble"] == "reversed"
    assert verdicts["with the TV, the ensemble reaches the goal more often than dropout disagreement"] == "undecided"
    with pytest.raises(ValueError, match="no noisy_tv run of icm with the TV for seeds \\[4\\]: make noisy-tv-results"):
        noisy_tv.claims([run for run in runs if not run.matches(reward="icm", tv=True, seed=4)])
