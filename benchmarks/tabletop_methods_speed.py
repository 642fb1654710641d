"""Samples per second of each tabletop exploration method (paper section 5.3) on each table, at the course sizes.

For every method of `minilib.experiments.tabletop.METHODS` on the 2D and the 3D table: one run of
`SAMPLES` actions (4 tables at a time, learning after each round: acting, the tables and learning all
counted), timed after a warm-up block. Run on an otherwise idle machine:
.venv/bin/python benchmarks/tabletop_methods_speed.py
"""

import time

import torch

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
    print(f"torch threads: {torch.get_num_threads()}; course sizes: {tabletop.TabletopConfig.for_budget('course').size} px, "
          f"R = {tabletop.TabletopConfig.for_budget('course').rotations}")
    for table in tabletop.TABLES:
        for method in tabletop.METHODS:
            print(f"{table} {method:32s} {samples_per_second(table, method):7.1f} samples/s", flush=True)


if __name__ == "__main__":
    main()
