"""The vec env rl-zoo builds for box-moving ids: the native batched env, with rl-zoo's monitor file.

rl-zoo builds every training and evaluation env with SB3's ``make_vec_env``: one Monitor-wrapped env
constructor per env, handed to a ``vec_env_cls``. For box-moving ids that class is
:func:`make_box_moving_vec_env`: :class:`envs.BoxMovingVecEnv` steps all envs as arrays (it reads
the env configuration from the constructors), so the per-env Monitor wrappers never step. The
episode statistics they would have written to rl-zoo's ``<rank>.monitor.csv`` (read by its
``plot_train`` script, with ``is_success`` when the config's ``monitor_kwargs`` asks for it) are
written instead by :class:`EpisodeMonitor`, from the Monitor-style infos the native env already emits.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from envs import BoxMovingVecEnv


class EpisodeMonitor(VecMonitor):
    """A ``VecMonitor`` that writes the env's own episode infos instead of recomputing them.

    ``VecMonitor`` builds every env's info dict on every step, which costs more than a step of the
    batched env; this reads only the infos of the envs whose episode just ended. Being a
    ``VecMonitor``, it also tells SB3's ``evaluate_policy`` that episode statistics are available.

    Parameters
    ----------
    venv : VecEnv
        An env whose ended episodes carry ``info["episode"] = {"r", "l", "t"}``.
    filename : str, optional
        The monitor CSV to write (none when None).
    info_keywords : tuple of str
        Info keys written next to the episode statistics, e.g. ``("is_success",)``.
    """

    def __init__(self, venv: VecEnv, filename: str | None = None,
                 info_keywords: tuple[str, ...] = ()) -> None:
        super().__init__(venv, filename, tuple(info_keywords))

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = np.flatnonzero(dones)
        self.episode_count += len(ended)
        if self.results_writer is not None:
            for index in ended:
                info = infos[index]
                extra = {key: info[key] for key in self.info_keywords}
                self.results_writer.write_row({**info["episode"], **extra})
        return obs, rewards, dones, infos


def _monitor_settings(env_fn: Callable[[], gym.Env]) -> tuple[str | None, tuple[str, ...]]:
    """The CSV path and info keywords of the Monitor that ``make_vec_env`` put around ``env_fn()``."""
    outer = env = env_fn()
    try:
        while not isinstance(env, Monitor) and isinstance(env, gym.Wrapper):
            env = env.env
        if not isinstance(env, Monitor):
            return None, ()
        writer = env.results_writer
        return (writer.file_handler.name if writer is not None else None), tuple(env.info_keywords)
    finally:
        outer.close()


def make_box_moving_vec_env(env_fns: Sequence[Callable[[], gym.Env]], **vec_env_kwargs: Any) -> VecEnv:
    """rl-zoo's ``vec_env_cls`` for box-moving ids: ``BoxMovingVecEnv`` under an :class:`EpisodeMonitor`."""
    venv = BoxMovingVecEnv(env_fns, **vec_env_kwargs)
    filename, info_keywords = _monitor_settings(env_fns[0])
    return EpisodeMonitor(venv, filename, info_keywords)
