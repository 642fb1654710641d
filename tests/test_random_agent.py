"""The random agent's floor of a game: made by the command line, read back where its settings were run, and played on
the spot with the same numbers where they were not."""

import numpy as np
import pytest

from minilib.experiments import minatar, random_agent
from minilib.experiments.random_agent import RandomAgentConfig


def test_every_game_the_notebooks_compare_with_a_random_agent_has_its_committed_run_and_reads_it_back(monkeypatch):
    monkeypatch.setattr(random_agent, "play", lambda config: pytest.fail(f"{config.run_name} was played, not read"))
    for sticky in (False, True):
        for game in minatar.CLAIM_GAMES:
            assert len(minatar.random_agent_returns(game, sticky)) == random_agent.EPISODES["minatar"]
        for game in ("Breakout", "Pong"):
            assert len(random_agent.returns("atari", game, sticky, 0.25)) == random_agent.EPISODES["atari"]
    assert len(random_agent.returns("atari", "Enduro", True, 0.25, episodes=8)) == 8


def test_a_committed_run_holds_the_scores_that_playing_its_settings_gives_now():
    committed = minatar.random_agent_returns("breakout", sticky=True)
    played = random_agent.play(RandomAgentConfig("minatar", "breakout", True, 0.25, 64))
    assert np.array_equal(committed, played) and played.std() > 0  # not a constant that would match anything


def test_sticky_actions_that_mean_another_probability_now_are_played_not_read(monkeypatch):
    monkeypatch.setattr(minatar, "STICKY_PROBABILITY", 0.5)  # what notebook 08 invites a learner to try
    played = []
    monkeypatch.setattr(random_agent, "play", lambda config: played.append(config) or np.zeros(config.episodes))
    minatar.random_agent_returns("breakout", sticky=True)
    minatar.random_agent_returns("breakout", sticky=False)  # sticky off means 0 however sticky is set: committed
    assert [config.sticky_probability for config in played] == [0.5]


def test_the_command_line_writes_one_row_an_episode_with_the_scores_of_its_settings(cli, tmp_path):
    status, _, _ = cli("random_agent", "--suite", "minatar", "--game", "freeway", "--no-sticky", "--episodes", "3")
    assert status is None
    runs = random_agent.read_runs("random_agent", RandomAgentConfig, "quick", tmp_path / "r")
    assert [row["episode"] for row in runs[0].rows] == [1, 2, 3]
    played = random_agent.play(RandomAgentConfig("minatar", "freeway", False, 0.0, 3))
    assert [row["score"] for row in runs[0].rows] == played.tolist()
