"""Set-up shared by the tests of the goal-conditioned algorithms (GCDQN, C-learning, CRL, CMD, GC-QR-DQN,
GCBC).

The algorithms sit on one base class, so their tests build the same tiny batches and models, make
the same save/load checks and run the same learning smoke test; keeping those here leaves each test file
with only what is specific to its algorithm. The ``env`` fixture they use lives in ``conftest.py``.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv

from envs import make_task
from envs.tasks import Task
from sb3_stitch import evaluate_stitching
from sb3_stitch.common.buffers import GoalReplaySamples
from sb3_stitch.common.off_policy import GoalConditionedAlgorithm

Algorithm = TypeVar("Algorithm", bound=GoalConditionedAlgorithm)

# A replay buffer far below the default million keeps building a model cheap; seed 0 fixes the weights.
SMALL: dict[str, Any] = {"buffer_size": 1000, "seed": 0}
# No hidden layer: the networks are linear in the raw cell codes, so numpy can recompute their outputs.
LINEAR: dict[str, Any] = {"net_arch": {"arch": "mlp", "hidden_sizes": ()}}
# Enough for ``learn(100)`` to make a few updates (the learned temperature leaves 1), in well under a second.
BRIEF_TRAINING: dict[str, Any] = {"batch_size": 16, "learning_starts": 40, "train_freq": 10,
                                  "gradient_steps": 5, "buffer_size": 400, "seed": 0}
# A budget of seconds: a short horizon (the 3x3 task takes about ten steps) separates positives from
# negatives (and, for TD C-learning, bootstraps) faster than gamma = 0.99, and one-hot cells make "same
# content" an easy feature.
SMOKE_KWARGS: dict[str, Any] = {"batch_size": 64, "learning_rate": 1e-3, "gamma": 0.9, "learning_starts": 800,
                                "train_freq": 25, "gradient_steps": 25, "buffer_size": 32_000, "seed": 0,
                                "policy_kwargs": {"encoding": "onehot"}}


def tiny_task() -> Task:
    """The 3x3 one-box task without stitching: the smallest task the algorithms can learn in seconds."""
    return make_task("no_stitching", grid_size=3, n_boxes=1)


def grid_batch(batch_size: int, seed: int = 0) -> GoalReplaySamples:
    """Random 3x3 grids: states, next states (whose roll gives C-learning's negatives) and relabeled goals.

    Hand-built rather than sampled from a buffer so that the numpy references see exactly the same inputs.
    """
    rng = np.random.default_rng(seed)
    obs, next_obs, goals = (torch.as_tensor(rng.integers(0, 12, size=(batch_size, 9), dtype=np.uint8))
                            for _ in range(3))
    zeros = torch.zeros(batch_size, 1)
    return GoalReplaySamples(
        observations={"observation": obs, "achieved_goal": obs, "desired_goal": goals},
        actions=torch.as_tensor(rng.integers(0, 6, size=(batch_size, 1))),
        next_observations={"observation": next_obs, "achieved_goal": next_obs, "desired_goal": goals},
        dones=zeros, rewards=zeros, mc_returns=None, goal_sources=torch.zeros(batch_size, dtype=torch.int8),
    )


def set_linear_weights(model: GoalConditionedAlgorithm, online_scale: float, target_scale: float) -> None:
    """Give the online and target critics of a :data:`LINEAR` action-value model fixed random weights.

    Different scales keep the two critics apart, so that a target computed from the wrong one fails.
    Monte-Carlo models have no target critic.
    """
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for network, scale in ((model.policy.critic, online_scale),
                               (model.policy.critic_target, target_scale)):
            if network is None:
                continue
            layer = network.layers[0]
            layer.weight.copy_(torch.randn(layer.weight.shape, generator=generator) * scale)
            layer.bias.copy_(torch.randn(layer.bias.shape, generator=generator) * scale)


def linear_outputs(network: torch.nn.Module, obs: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Outputs ``(E, B, A)`` of a linear ensemble on raw cell codes, in float64: [s, g] @ W[e] + b[e]."""
    layer = network.layers[0]
    inputs = np.concatenate([obs, goals], axis=1).astype(np.float64)
    return inputs @ layer.weight.detach().numpy().astype(np.float64) + layer.bias.detach().numpy()


def log_sigmoid(x: np.ndarray) -> np.ndarray:
    """log sigmoid(x), stable for large |x|: the numpy references' classifier log-likelihoods."""
    return -np.logaddexp(0.0, -x)


def linear_embeddings(model: GoalConditionedAlgorithm, obs: np.ndarray, actions: np.ndarray,
                      goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi(s, onehot(a)) and psi(g) ``(E, B, repr_dim)`` of CRL's (and CMD's) linear encoders, in float64.

    With the raw encoding the encoders' features are the cell codes themselves.
    """
    phi_layer, psi_layer = model.policy.phi.layers[0], model.policy.psi.layers[0]
    phi_inputs = np.concatenate([obs.astype(np.float64), np.eye(6)[actions]], axis=1)
    phi = phi_inputs @ phi_layer.weight.detach().numpy() + phi_layer.bias.detach().numpy()
    psi = goals.astype(np.float64) @ psi_layer.weight.detach().numpy() + psi_layer.bias.detach().numpy()
    return phi, psi


def numpy_contrastive_loss(logits: np.ndarray, loss: str, penalty: float) -> float:
    """CRL's contrastive losses (which CMD reuses) written out: per member, then averaged."""
    eye = np.eye(logits.shape[1])
    lse = np.log(np.exp(logits).sum(axis=2))
    if loss == "sigmoid_bce":
        value = -np.mean(eye * log_sigmoid(logits) + (1 - eye) * log_sigmoid(-logits))
    else:
        value = -np.mean(np.diagonal(logits, axis1=1, axis2=2) - lse)
    return value + penalty * np.mean(lse ** 2)


def assert_round_trip(model: Algorithm, env: VecEnv, path: Path) -> Algorithm:
    """Save ``model``, load it back on ``env``, check what every algorithm must keep, return the copy.

    The temperature (learned, so moved from 1, unless the algorithm fixes it) and the greedy actions must
    survive; the caller checks its own settings.
    """
    model.save(path)
    loaded = type(model).load(path, env=env)
    alpha = model.policy.temperature.alpha.item()
    assert loaded.policy.temperature.alpha.item() == alpha and (alpha != 1.0) == model.learns_temperature
    obs = {key: np.stack([space.sample() for _ in range(8)]) for key, space in env.observation_space.items()}
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])
    return loaded


def assert_learns_tiny_task(algorithm: type[GoalConditionedAlgorithm], total_timesteps: int, *,
                            policy_kwargs: dict[str, Any] | None = None, threshold: float = 0.3,
                            task: Task | None = None, **kwargs: Any) -> None:
    """Train on ``task`` (default :func:`tiny_task`) with :data:`SMOKE_KWARGS`; require ``threshold`` success.

    A uniform policy ends about 5% of the tiny task's episodes solved (2% on 4x4). ``policy_kwargs`` are
    added to the one-hot encoding, ``kwargs`` (the algorithm's own settings) override the rest.
    """
    task = tiny_task() if task is None else task
    smoke = {**SMOKE_KWARGS, "policy_kwargs": {**SMOKE_KWARGS["policy_kwargs"], **(policy_kwargs or {})}}
    env = task.make_vec_env("train", n_envs=16, seed=0)
    model = algorithm("MultiInputPolicy", env, **{**smoke, **kwargs})
    model.learn(total_timesteps)
    success = evaluate_stitching(model, task, n_episodes=100, seed=0)["train"].success
    assert success >= threshold, success


# A run config small enough for end-to-end CLI and rl-zoo tests (seconds, not minutes).
TINY_CONFIG = {
    "n_envs": 4,
    "n_timesteps": 400,
    "policy": "MultiInputPolicy",
    "buffer_size": 800,
    "learning_starts": 100,
    "batch_size": 16,
    "train_freq": 50,
    "gradient_steps": 2,
    "policy_kwargs": {"net_arch": {"arch": "mlp", "hidden_sizes": [16]}},
}


def flat_state(path: Path) -> dict[str, object]:
    """Every tensor and number of the policy and of its optimizers in a model.zip, by path."""
    archive = zipfile.ZipFile(path)
    flat: dict[str, object] = {}

    def walk(value, prefix):
        if isinstance(value, dict):
            for key, item in value.items():
                walk(item, f"{prefix}/{key}")
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                walk(item, f"{prefix}/{i}")
        else:
            flat[prefix] = value

    for name in ("policy.pth", "policy.optimizer.pth", "policy.temperature_optimizer.pth"):
        walk(torch.load(io.BytesIO(archive.read(name)), weights_only=False), name)
    return flat


def assert_same_model(expected_zip: Path, actual_zip: Path) -> None:
    """Two saved models hold bitwise the same weights and optimizer states (a run that ends as another)."""
    expected, actual = flat_state(expected_zip), flat_state(actual_zip)
    assert expected.keys() == actual.keys()
    for key, value in expected.items():
        if torch.is_tensor(value):
            assert torch.equal(value, actual[key]), f"{key} differs"
        else:
            assert value == actual[key], f"{key} differs"
