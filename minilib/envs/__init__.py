"""Gymnasium environments of the project, registered under `minilib/...` ids on import."""

from gymnasium.envs.registration import register, registry

from minilib.envs.noisy_mnist import NoisyMNIST

ENVIRONMENTS = {
    "minilib/NoisyMNIST-v0": "minilib.envs.noisy_mnist:NoisyMNIST",
}

for _env_id, _entry_point in ENVIRONMENTS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry_point)

__all__ = ["NoisyMNIST", "ENVIRONMENTS"]
