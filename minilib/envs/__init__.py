"""Gymnasium environments of the project, registered under `minilib/...` ids on import (MinAtar's games as
`minilib/MinAtar-<Game>-v0`), the Atari pipeline, and the vector env that every trainer steps."""

from gymnasium.envs.registration import register, registry

from minilib.envs.atari import AtariVector, make_atari
from minilib.envs.minatar import GAMES as MINATAR_GAMES
from minilib.envs.minatar import MinAtar, make_minatar
from minilib.envs.noisy_mnist import NoisyMNIST
from minilib.envs.noisy_tv_maze import NoisyTVMaze
from minilib.envs.tabletop2d import Tabletop2D
from minilib.envs.tabletop3d import Tabletop3D
from minilib.envs.vector import make_vector_env

ENVIRONMENTS = {
    "minilib/NoisyMNIST-v0": "minilib.envs.noisy_mnist:NoisyMNIST",
    "minilib/NoisyTVMaze-v0": "minilib.envs.noisy_tv_maze:NoisyTVMaze",
    "minilib/Tabletop2D-v0": "minilib.envs.tabletop2d:Tabletop2D",
    "minilib/Tabletop3D-v0": "minilib.envs.tabletop3d:Tabletop3D",
}
MINATAR_IDS = {f"minilib/MinAtar-{title}-v0": game for game, title in MINATAR_GAMES.items()}  # sticky=0.25 unless told

for _env_id, _entry_point in ENVIRONMENTS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry_point)
for _env_id, _game in MINATAR_IDS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point="minilib.envs.minatar:MinAtar", kwargs={"game": _game})

__all__ = [
    "NoisyMNIST",
    "NoisyTVMaze",
    "Tabletop2D",
    "Tabletop3D",
    "make_atari",
    "AtariVector",
    "MinAtar",
    "make_minatar",
    "ENVIRONMENTS",
    "MINATAR_IDS",
    "make_vector_env",
]
