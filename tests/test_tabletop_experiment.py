import numpy as np
import pytest

from minilib.experiments import tabletop


def test_bad_tabletop_configs_name_the_valid_choices():
    with pytest.raises(ValueError, match="choose one of differentiable, reinforce_curiosity, reinforce_disagreement, random"):
        tabletop.TabletopConfig.for_budget("quick", method="dqn")
    with pytest.raises(ValueError, match="choose one of 2d, 3d"):
        tabletop.TabletopConfig.for_budget("quick", table="4d")
    with pytest.raises(ValueError, match="multiple of log_every"):
        tabletop.TabletopConfig.for_budget("quick", samples=50)


@pytest.mark.parametrize("method", tabletop.METHODS)
def test_every_method_logs_interaction_rates_that_add_up_to_its_interactions(method):
    config = tabletop.TabletopConfig.for_budget("quick", method=method, samples=80, log_every=40)
    run = tabletop.TabletopRun(config)
    rows = run.train(progress=False)
    assert [r["samples"] for r in rows] == [40, 80]
    assert all(0.0 <= r["interaction_rate"] <= 1.0 for r in rows)
    assert rows[-1]["interactions"] == round(sum(r["interaction_rate"] for r in rows) * config.log_every)
    if method != "random":
        assert np.isfinite(rows[-1]["model_loss"]) and run.explorer.buffer.size == 80
    rate = tabletop.evaluate(run, steps=20, reset_every=10)
    assert 0.0 <= rate <= 1.0


def test_samples_to_reach_finds_the_first_row_at_the_rate():
    rows = [{"samples": 100, "interaction_rate": 0.1}, {"samples": 200, "interaction_rate": 0.4}, {"samples": 300, "interaction_rate": 0.3}]
    assert tabletop.samples_to_reach(rows, 0.3) == 200.0
    assert np.isnan(tabletop.samples_to_reach(rows, 0.5))
