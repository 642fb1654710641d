"""Which memory layout the tabletop's rotated fully convolutional nets should run in on this CPU: the channels-last
one that `nets.RotatedFCN` uses, or PyTorch's default (contiguous NCHW).

Times one forward model's outcome map of every action (no gradient: the straight-through policy's step asks it
of 5 members) and its forward + backward (a model step, a policy step), both layouts in the same run, at the
course's 32 px x 8 orientations and the larger setups' 64 px x 8 and 64 px x 16, for a batch of 4 states.
Run on an otherwise idle machine: .venv/bin/python benchmarks/rotated_fcn_layout.py
(writes benchmarks/results/rotated_fcn_layout.json)
"""

import copy
import time

import torch
from _lib.record import write_results

from minilib.nets import ActionMapForwardNet, rotate

SIZES = ((32, 8), (64, 8), (64, 16))  # (pixels a side, orientations)
BATCH, WIDTH, OUTPUTS, REPEATS = 4, 16, 8, 10


def time_it(step) -> float:
    for _ in range(2):
        step()
    start = time.perf_counter()
    for _ in range(REPEATS):
        step()
    return (time.perf_counter() - start) / REPEATS


def contiguous_twin(net: ActionMapForwardNet) -> ActionMapForwardNet:
    """The same net, its kernels and images in PyTorch's default layout."""
    twin = copy.deepcopy(net)
    twin.fcn.to(memory_format=torch.contiguous_format)
    twin._maps = lambda images, angles: rotate(twin.fcn(rotate(images, angles, "border")), -angles)
    return twin


def main() -> None:
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    results = {}
    for size, rotations in SIZES:
        net = ActionMapForwardNet((4, size, size), rotations, WIDTH, outputs=OUTPUTS)
        layouts = {"channels_last": net, "contiguous": contiguous_twin(net)}
        obs = torch.rand(BATCH, 4, size, size)
        assert torch.allclose(layouts["channels_last"].outcome_map(obs), layouts["contiguous"].outcome_map(obs), atol=1e-5)
        name = f"{size} px x {rotations} ({2 * rotations * size * size:,} actions)"
        results[name] = {}
        for layout, model in layouts.items():

            def forward():
                with torch.no_grad():
                    model.outcome_map(obs)

            def forward_backward():
                model.zero_grad()
                model.outcome_map(obs).square().mean().backward()

            results[name][layout] = {"forward_s": time_it(forward), "forward_backward_s": time_it(forward_backward)}
        speedup = {k: results[name]["contiguous"][k] / results[name]["channels_last"][k] for k in results[name]["contiguous"]}
        results[name]["speedup"] = speedup
        print(
            f"{name:32s} forward {results[name]['channels_last']['forward_s'] * 1e3:6.1f} ms channels-last, "
            f"{results[name]['contiguous']['forward_s'] * 1e3:6.1f} ms contiguous (x{speedup['forward_s']:.2f}); "
            f"forward + backward x{speedup['forward_backward_s']:.2f}",
            flush=True,
        )
    write_results(__file__, {"seconds": results}, {"batch": BATCH, "width": WIDTH, "outputs": OUTPUTS, "repeats": REPEATS})


if __name__ == "__main__":
    main()
