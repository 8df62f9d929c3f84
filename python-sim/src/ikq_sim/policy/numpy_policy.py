"""The shipped SAC actor as numpy: deterministic action = tanh(mu(MLP(obs))). No torch."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

SHIPPED_POLICY = "reach_sac.npz"  # the Kinova3's
# Each robot's shipped actor (package data in ikq_sim/policy/).
SHIPPED_POLICIES = {"kinova3": SHIPPED_POLICY, "panda": "panda_reach_sac.npz"}


class NumpyPolicy:
    """Weights exported from a Stable-Baselines3 SAC actor (ReLU MLP, then a linear mean)."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], obs_dim: int):
        if not weights:
            raise ValueError("policy has no layers")
        self.layers = weights
        self.obs_dim = obs_dim

    @staticmethod
    def load(path: str | Path | None = None, robot: str = "kinova3") -> NumpyPolicy:
        """Load an exported policy (.npz); `robot`'s shipped one when no path is given."""
        if path is None:
            src = resources.files("ikq_sim") / "policy" / SHIPPED_POLICIES[robot]
            with resources.as_file(src) as p:
                return NumpyPolicy.load(p)
        with np.load(path, allow_pickle=False) as z:  # data only, never code
            n = int(z["n_layers"])
            layers = [
                (z[f"w{i}"].astype(np.float64), z[f"b{i}"].astype(np.float64)) for i in range(n)
            ]
            return NumpyPolicy(layers, int(z["obs_dim"]))

    def save(self, path: str | Path) -> None:
        arrays = {"n_layers": np.array(len(self.layers)), "obs_dim": np.array(self.obs_dim)}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"], arrays[f"b{i}"] = w.astype(np.float32), b.astype(np.float32)
        np.savez_compressed(path, **arrays)

    def act(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has {x.shape[-1]} values, policy expects {self.obs_dim}")
        for w, b in self.layers[:-1]:
            x = np.maximum(x @ w.T + b, 0.0)
        w, b = self.layers[-1]
        return np.tanh(x @ w.T + b)


def from_sb3(model) -> NumpyPolicy:
    """Extract the deterministic actor of an SB3 SAC model (needs torch, i.e. the [train] extra)."""
    actor = model.policy.actor
    layers = []
    for mod in actor.latent_pi:
        if hasattr(mod, "weight"):
            layers.append(
                (
                    mod.weight.detach().cpu().double().numpy(),
                    mod.bias.detach().cpu().double().numpy(),
                )
            )
    layers.append(
        (
            actor.mu.weight.detach().cpu().double().numpy(),
            actor.mu.bias.detach().cpu().double().numpy(),
        )
    )
    return NumpyPolicy(layers, int(model.observation_space.shape[0]))
