"""Gymnasium environments of the project, registered under `minilib/...` ids on import, and the Atari pipeline."""

from gymnasium.envs.registration import register, registry

from minilib.envs.atari import AtariVector, make_atari
from minilib.envs.noisy_mnist import NoisyMNIST
from minilib.envs.noisy_tv_maze import NoisyTVMaze

ENVIRONMENTS = {
    "minilib/NoisyMNIST-v0": "minilib.envs.noisy_mnist:NoisyMNIST",
    "minilib/NoisyTVMaze-v0": "minilib.envs.noisy_tv_maze:NoisyTVMaze",
}

for _env_id, _entry_point in ENVIRONMENTS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry_point)

__all__ = ["NoisyMNIST", "NoisyTVMaze", "make_atari", "AtariVector", "ENVIRONMENTS"]
