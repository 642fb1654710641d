"""Samples per second of each tabletop exploration method (paper section 5.3) on each table, at the course sizes.

For every method of `minilib.experiments.tabletop.METHODS` on the 2D and the 3D table: one run of
`SAMPLES` actions (4 tables at a time, learning after each round: acting, the tables and learning all
counted), timed after a warm-up block. Run on an otherwise idle machine:
.venv/bin/python benchmarks/tabletop_methods_speed.py (writes benchmarks/results/tabletop_methods_speed.json)
"""

import time

import torch
from _lib.record import write_results

from minilib.experiments import tabletop

SAMPLES, WARM_UP = 300, 100


def samples_per_second(table: str, method: str) -> float:
    config = tabletop.TabletopConfig.for_budget("course", table=table, method=method, samples=WARM_UP + SAMPLES)
    run = tabletop.TabletopRun(config)
    run.next_row()  # warm-up: allocations, the first model steps
    start = time.perf_counter()
    run.train(progress=False)
    return SAMPLES / (time.perf_counter() - start)


def main() -> None:
    course = tabletop.TabletopConfig.for_budget("course")
    print(f"torch threads: {torch.get_num_threads()}; course sizes: {course.size} px, R = {course.rotations}")
    results = {}
    for table in tabletop.TABLES:
        results[table] = {}
        for method in tabletop.METHODS:
            results[table][method] = samples_per_second(table, method)
            print(f"{table} {method:32s} {results[table][method]:7.1f} samples/s", flush=True)
    write_results(
        __file__,
        {"samples_per_s": results},
        {
            "budget": "course",
            "size": course.size,
            "rotations": course.rotations,
            "samples": SAMPLES,
            "warm_up": WARM_UP,
            "policy_steps": tabletop.POLICY_STEPS,
        },
    )


if __name__ == "__main__":
    main()
