"""Where a MinAtar run's time goes, and which levers could make it faster: the question before making the scale
curve's 40 runs (notebook 08) again.

Profiles `UPDATES` PPO updates of sticky Breakout with disagreement at the course sizes on one thread (cProfile):
the shares of the rollout (of it, the policy's passes and MinAtar's steps), the reward module's scoring of the
rollout, PPO's policy steps and the reward module's training steps. Then times the run's own layers at the batches
they see (the rollout's 16 observations, a minibatch's 256): the dense layers' GFLOP/s in fp32, against which a
batched ensemble of seeds could only save overhead, and under bf16 autocast (`PPOConfig.bf16`), the one lever that
changes the arithmetic (`ppo_speed.py` measures the layouts and bf16 over whole updates).
Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/minatar_run_profile.py (writes
benchmarks/results/minatar_run_profile.json; about a minute).
"""

import cProfile
import pstats
import time

import torch
from _lib.record import write_results

from minilib.experiments.minatar import MinAtarConfig, MinAtarRun

GAME, REWARD, UPDATES, REPEATS = "breakout", "disagreement", 20, 300
# the parts of an update, by the function that does each (minilib/ppo.py, minilib/envs/minatar.py)
PARTS = {
    "rollout": "collect",
    "rollout: the policy's passes": "act",
    "rollout: MinAtar's steps": "step",
    "the rollout's rewards": "intrinsic_rewards",
    "PPO's policy steps": "policy_step",
    "the reward module's training": "reward_step",
}
PART_FILES = {"step": "envs/minatar.py"}


def profile_shares() -> dict[str, float]:
    """Each part's share of the time of UPDATES updates (cumulative time of its function over the whole)."""
    config = MinAtarConfig.for_budget("course", game=GAME, reward=REWARD, sticky=True, seed=0, total_steps=UPDATES * 2048)
    run = MinAtarRun(config)
    profiler = cProfile.Profile()
    profiler.enable()
    run.train(progress=False)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = max(cumulative for (_, _, name), (_, _, _, cumulative, _) in stats.items() if name == "run_update")
    shares = {}
    for part, function in PARTS.items():
        where = PART_FILES.get(function, "minilib/")
        shares[part] = sum(
            cumulative / total
            for (path, _, name), (_, _, _, cumulative, _) in stats.items()
            if name == function and where in path
        )
    return shares


def seconds_per_call(module: torch.nn.Module, x: torch.Tensor, bf16: bool = False) -> float:
    """The median of three timings of REPEATS forward passes (no autograd), after a warm-up."""
    timings = []
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        for _ in range(20):
            module(x)
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(REPEATS):
                module(x)
            timings.append((time.perf_counter() - start) / REPEATS)
    return sorted(timings)[1]


def layer_speeds() -> dict[str, float]:
    """The policy's largest dense layer and a forward model's hidden layer, timed at the batches they see."""
    torch.manual_seed(0)
    found = {}
    for name, (inputs, outputs) in {"policy trunk 1024->128": (1024, 128), "forward model 131->128": (131, 128)}.items():
        layer = torch.nn.Linear(inputs, outputs)
        for batch in (16, 256):
            x = torch.randn(batch, inputs)
            for precision, bf16 in (("fp32", False), ("bf16", True)):
                seconds = seconds_per_call(layer, x, bf16)
                found[f"{name}, batch {batch}, {precision}: GFLOP/s"] = 2 * batch * inputs * outputs / seconds / 1e9
    return found


def main() -> None:
    torch.set_num_threads(1)
    results = {f"share of an update: {part}": share for part, share in profile_shares().items()} | layer_speeds()
    for name, value in results.items():
        print(f"{name:55s} {value:10.3f}")
    write_results(__file__, results, {"game": GAME, "reward": REWARD, "sticky": True, "budget": "course", "updates": UPDATES})


if __name__ == "__main__":
    main()
