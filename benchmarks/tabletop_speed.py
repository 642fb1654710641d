"""Speed of the tabletop environments (paper section 5.3), three objects on the table.

Prints, for Tabletop2D and Tabletop3D at 64 pixels (8 orientations) and 224 pixels (16, the paper's),
env steps per second with uniformly random actions (mostly empty table: few are simulated) and with
actions aimed near an object (most touch one), the share of those that interact, and for Tabletop3D the
renders per second of one observation (RGB + depth). Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/tabletop_speed.py
(writes benchmarks/results/tabletop_speed.json)
"""

import time

import numpy as np
from _lib.record import write_results

from minilib.envs import Tabletop2D, Tabletop3D
from minilib.envs.tabletop import encode_action, table_to_pixel

SETTINGS = ((64, 8), (224, 16))
N_OBJECTS = 3
STEPS = {"Tabletop2D": 2000, "Tabletop3D": 300}
RENDERS = 200


def aimed_action(env, rng: np.random.Generator) -> int:
    """A random primitive and orientation at a pixel within about 0.06 of a random object's centre."""
    point = env.poses()[rng.integers(len(env.objects)), :2] + rng.normal(0.0, 0.06, size=2)
    primitive, rotation = int(rng.integers(2)), int(rng.integers(env.rotations))
    return encode_action(primitive, rotation, *table_to_pixel(point, env.size), env.rotations, env.size)


def steps_per_second(env, n_steps: int, aimed: bool) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    interactions = 0
    start = time.perf_counter()
    for _ in range(n_steps):
        action = aimed_action(env, rng) if aimed else int(rng.integers(env.action_space.n))
        _, _, _, truncated, info = env.step(action)
        interactions += info["interaction"]
        if truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start), interactions / n_steps


def renders_per_second(env, n_renders: int = RENDERS) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(n_renders):
        env._observation()
    return n_renders / (time.perf_counter() - start)


def main() -> None:
    results = {}
    for cls in (Tabletop2D, Tabletop3D):
        for size, rotations in SETTINGS:
            env = cls(size=size, rotations=rotations, n_objects=N_OBJECTS)
            parts, result = [], {}
            for kind in ("random", "aimed"):
                speed, rate = steps_per_second(env, STEPS[cls.__name__], aimed=kind == "aimed")
                parts.append(f"{kind} {speed:5.0f} steps/s ({rate:.0%} interact)")
                result |= {f"{kind}_steps_per_s": speed, f"{kind}_interaction_share": rate}
            if cls is Tabletop3D:
                result["renders_per_s"] = renders_per_second(env)
                parts.append(f"{result['renders_per_s']:.0f} renders/s (RGB + depth)")
            print(f"{cls.__name__} {size}px R={rotations}: " + ", ".join(parts), flush=True)
            results[f"{cls.__name__} {size}px R={rotations}"] = result
            env.close()
    write_results(
        __file__, results, {"sizes_and_rotations": SETTINGS, "n_objects": N_OBJECTS, "steps": STEPS, "renders": RENDERS}
    )


if __name__ == "__main__":
    main()
