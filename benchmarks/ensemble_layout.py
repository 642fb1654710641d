"""Which ensemble layout is fastest on this CPU: a Python loop over K members, or one vmapped call?

Times forward + backward + Adam step of a ForwardEnsemble's loss for the Noisy MNIST sizes and the
reference Atari sizes, as the loop that minilib uses against torch.func.vmap over stacked members.
Run: .venv/bin/python benchmarks/ensemble_layout.py (writes benchmarks/results/ensemble_layout.json)
"""

import copy
import time

import torch
from _lib.record import write_results
from torch.func import functional_call, stack_module_state, vmap

from minilib.ensemble import ForwardEnsemble

SIZES = {
    "Noisy MNIST (D=10, hidden 128, 1 block, B=64)": dict(feat_dim=10, hidden=128, n_blocks=1, batch=64, n_actions=1),
    "Atari reference (D=512, hidden 512, 4 blocks, B=256)": dict(
        feat_dim=512, hidden=512, n_blocks=4, batch=256, n_actions=18
    ),
}


def time_it(step, repeats: int) -> float:
    for _ in range(3):
        step()
    start = time.perf_counter()
    for _ in range(repeats):
        step()
    return (time.perf_counter() - start) / repeats


def main() -> None:
    torch.manual_seed(0)
    results, repeats_of = {}, {}
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for name, size in SIZES.items():
        ensemble = ForwardEnsemble(5, size["feat_dim"], size["n_actions"], size["hidden"], size["n_blocks"])
        feat, target = torch.randn(size["batch"], size["feat_dim"]), torch.randn(size["batch"], size["feat_dim"])
        act = torch.randint(size["n_actions"], (size["batch"],))
        loop_optimiser = torch.optim.Adam(ensemble.parameters(), lr=1e-4)

        def loop_step():
            loop_optimiser.zero_grad()
            ensemble.loss(feat, act, target).backward()
            loop_optimiser.step()

        params, buffers = stack_module_state(list(ensemble.members))
        params = {k: v.detach().requires_grad_() for k, v in params.items()}
        template = copy.deepcopy(ensemble.members[0]).to("meta")
        vmap_optimiser = torch.optim.Adam(params.values(), lr=1e-4)

        def vmapped_step():
            vmap_optimiser.zero_grad()
            preds = vmap(lambda p, b: functional_call(template, (p, b), (feat, act)))(params, buffers)
            per_sample = ((preds - target) ** 2).mean(-1)
            (ensemble.masks(size["batch"]) * per_sample).mean(1).sum().backward()
            vmap_optimiser.step()

        repeats = 200 if size["hidden"] < 512 else 20
        loop, vmapped = time_it(loop_step, repeats), time_it(vmapped_step, repeats)
        print(
            f"{name}: loop {loop * 1e3:.2f} ms/update, vmap {vmapped * 1e3:.2f} ms/update, "
            f"vmap / loop = {vmapped / loop:.2f} (above 1: the loop is faster)"
        )
        results[name] = {
            "loop_ms_per_update": loop * 1e3,
            "vmap_ms_per_update": vmapped * 1e3,
            "vmap_over_loop": vmapped / loop,
        }
        repeats_of[name] = repeats
    write_results(
        __file__,
        results,
        {
            "members": 5,
            "sizes": SIZES,
            "repeats": repeats_of,
            "warm_up": 3,
            "timed": "forward + backward + Adam step, the mean over the repeats",
        },
    )


if __name__ == "__main__":
    main()
