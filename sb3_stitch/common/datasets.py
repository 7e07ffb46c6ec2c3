"""Offline datasets of box-moving episodes in Minari's format, and their bulk load into the replay buffer.

The format lives here, beside the buffer it feeds, so that the writer (``analysis.datasets``, which
generates episodes with the exact planner) and the reader (offline training) share one definition.
A dataset directory is a Minari dataset: ``DIR/data/metadata.json`` and ``DIR/data/main_data.hdf5``,
one HDF5 group per episode whose Dict observations carry the GoalEnv keys (``observation``,
``achieved_goal``, ``desired_goal``). Its metadata holds the usual Minari keys (``dataset_id``
``box_moving/<task id>/<kind>-v0``, an ``env_spec`` of ``BoxMoving-v0`` with the train split's kwargs,
the test split as ``eval_env_spec``) and, under :data:`METADATA_KEY`, what :class:`DatasetInfo` names.
Placed at ``$MINARI_DATASETS_PATH/<dataset_id>``, ``minari.load_dataset(dataset_id)`` reads it as it is.

Minari (with h5py) is imported only when a dataset is read or written: ``import sb3_stitch`` stays light.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from envs import Task, task_from_id
from sb3_stitch.common.buffers import GoalRelabelingReplayBuffer
from sb3_stitch.errors import DatasetError

KINDS = ("expert", "noisy", "explore")  # the generators of analysis.datasets
METADATA_KEY = "box_moving"  # the metadata entry with the DatasetInfo fields
DATA_DIR = "data"  # Minari's folder of a dataset (its metadata.json and main_data.hdf5)
OBSERVATION_KEYS = ("observation", "achieved_goal", "desired_goal")
HDF5_FILE = "main_data.hdf5"  # Minari's HDF5 storage file in DATA_DIR


@dataclasses.dataclass(frozen=True)
class DatasetInfo:
    """What a dataset is: the task and split its episodes follow, and how they were generated.

    ``planner_version`` is :data:`analysis.planner.PLANNER_VERSION` when the episodes were made, so that
    datasets made by planners that choose other optimal plans are told apart.
    """

    task_id: str
    kind: str
    epsilon: float
    seed: int
    planner_version: int
    split: str = "train"

    @property
    def dataset_id(self) -> str:
        """Minari's id of the dataset (``namespace/name-vN``)."""
        return f"{METADATA_KEY}/{self.task_id}/{self.kind}-v0"

    @property
    def task(self) -> Task:
        return task_from_id(self.task_id)


class Episodes(NamedTuple):
    """E episodes one after another, as arrays: what the generator writes and the buffer takes.

    ``observations[key]`` is ``(sum(lengths + 1), C)`` uint8 (each episode's states, its first and
    last included), ``actions`` ``(sum(lengths),)``, ``rewards`` the env's reward after each action,
    ``lengths`` ``(E,)`` transitions per episode and ``terminated`` ``(E,)`` whether an episode's last
    step terminated it (the box-moving env never terminates: episodes end truncated, at the goal or
    at the time limit).
    """

    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    lengths: np.ndarray
    terminated: np.ndarray

    @property
    def n_transitions(self) -> int:
        return int(self.lengths.sum())


class OfflineDataset(NamedTuple):
    """A dataset read back: its :class:`DatasetInfo` and all its episodes."""

    info: DatasetInfo
    episodes: Episodes


def _minari() -> Any:
    try:
        import minari
    except ImportError:  # pragma: no cover - installed with the package
        raise ImportError('offline datasets need minari with its HDF5 storage: pip install "minari[hdf5]"') \
            from None
    return minari


def _env_spec(task: Task, split: str) -> gym.envs.registration.EnvSpec:
    """``BoxMoving-v0`` with the split's kwargs, so that Minari's ``recover_environment`` builds it."""
    return dataclasses.replace(gym.spec("BoxMoving-v0"), kwargs=task.env_kwargs(split))


def check_new_dataset_dir(path: str | Path) -> Path:
    """``path``, refused (DatasetError) when it exists: a dataset is never written over another."""
    path = Path(path)
    if path.exists():
        raise DatasetError(f"--out {path} already exists: choose a new directory (a dataset is never "
                           f"written into or over another)")
    return path


def write_dataset(path: str | Path, info: DatasetInfo, batches: Iterable[Episodes]) -> Path:
    """Write ``batches`` of episodes as a new Minari dataset at ``path``; returns ``path``.

    The metadata goes through Minari's storage API. The episodes are written with h5py in the layout
    Minari's HDF5 storage reads (group ``episode_<i>`` with attributes ``id`` and ``total_steps``, an
    ``observations`` group of one dataset per key, then ``actions``, ``rewards``, ``terminations`` and
    ``truncations``), but as contiguous datasets: Minari's own writer makes every tiny episode array
    resizable and chunked, which for short episodes took 4x the disk and twice the time.

    The dataset is built in a hidden sibling directory and renamed to ``path`` once complete, so an
    interrupted generation never leaves a dataset that reads as whole.
    """
    path = check_new_dataset_dir(path).absolute()  # Minari's size count joins relative paths twice
    minari = _minari()
    from minari.dataset.minari_storage import MinariStorage

    task = info.task
    env = task.make_env(info.split)
    building = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    if building.exists():
        shutil.rmtree(building)
    building.mkdir(parents=True)
    try:
        storage = MinariStorage.new(building / DATA_DIR, observation_space=env.observation_space,
                                    action_space=env.action_space, env_spec=_env_spec(task, info.split),
                                    data_format="hdf5")
        n_episodes, n_steps = _write_episodes(building / DATA_DIR / HDF5_FILE, batches)
        storage.update_metadata({
            "dataset_id": info.dataset_id, "minari_version": minari.__version__,
            "total_episodes": n_episodes, "total_steps": n_steps, "dataset_size": storage.get_size(),
            "algorithm_name": f"exact planner ({info.kind})",
            "eval_env_spec": _env_spec(task, "test").to_json(),
            "description": f"{info.kind} episodes of the {info.split} split of {info.task_id} (sb3-stitch)",
            METADATA_KEY: dataclasses.asdict(info),
        })
    except BaseException:  # Ctrl-C included: nothing half-written stays behind
        shutil.rmtree(building)
        raise
    os.rename(building, path)
    return path


def _write_episodes(file_path: Path, batches: Iterable[Episodes]) -> tuple[int, int]:
    """Append every episode of ``batches`` to the HDF5 file in Minari's layout; (episodes, steps)."""
    import h5py

    n_episodes = n_steps = 0
    with h5py.File(file_path, "a", track_order=True) as file:
        for batch in batches:
            state_ends = np.cumsum(batch.lengths + 1).tolist()
            step_ends = np.cumsum(batch.lengths).tolist()
            for index, length in enumerate(batch.lengths.tolist()):
                group = file.create_group(f"episode_{n_episodes}")
                group.attrs.update({"id": n_episodes, "total_steps": length})
                observations = group.create_group("observations")
                for key, value in batch.observations.items():
                    observations.create_dataset(key, data=value[state_ends[index] - length - 1:
                                                                 state_ends[index]])
                steps = slice(step_ends[index] - length, step_ends[index])
                last = np.arange(length) == length - 1
                group.create_dataset("actions", data=batch.actions[steps])
                group.create_dataset("rewards", data=batch.rewards[steps])
                group.create_dataset("terminations", data=last & batch.terminated[index])
                group.create_dataset("truncations", data=last & ~batch.terminated[index])
                n_episodes += 1
            n_steps += batch.n_transitions
    return n_episodes, n_steps


def read_info(path: str | Path) -> DatasetInfo:
    """The :class:`DatasetInfo` of the dataset at ``path`` (DatasetError when it is not one of ours)."""
    path = Path(path)
    metadata_file = path / DATA_DIR / "metadata.json"
    if not metadata_file.is_file():
        what = "does not exist" if not path.exists() else f"holds no {DATA_DIR}/metadata.json"
        raise DatasetError(f"dataset {path} {what}: give a directory written by `sb3-stitch dataset`")
    try:
        metadata = json.loads(metadata_file.read_text())
    except ValueError as error:
        raise DatasetError(f"{metadata_file} is not JSON: {error}") from None
    fields = metadata.get(METADATA_KEY)
    names = [field.name for field in dataclasses.fields(DatasetInfo)]
    if not isinstance(fields, Mapping) or not set(names) <= set(fields):
        raise DatasetError(f"dataset {path} is a Minari dataset without the {METADATA_KEY!r} metadata "
                           f"({', '.join(names)}) that `sb3-stitch dataset` writes")
    return DatasetInfo(**{name: fields[name] for name in names})


def read_dataset(path: str | Path) -> OfflineDataset:
    """All episodes of the dataset at ``path``, read through Minari's own loader."""
    info = read_info(path)
    dataset = _minari().MinariDataset(Path(path) / DATA_DIR)
    episodes = list(dataset.iterate_episodes())
    if not episodes:
        raise DatasetError(f"dataset {path} holds no episode")
    return OfflineDataset(info, Episodes(
        observations={key: np.concatenate([episode.observations[key] for episode in episodes])
                      for key in OBSERVATION_KEYS},
        actions=np.concatenate([episode.actions for episode in episodes]).astype(np.int64),
        rewards=np.concatenate([episode.rewards for episode in episodes]).astype(np.float32),
        lengths=np.array([len(episode) for episode in episodes], dtype=np.int64),
        terminated=np.array([bool(episode.terminations[-1]) for episode in episodes])))


def check_dataset_task(info: DatasetInfo, task: Task, path: str | Path) -> None:
    """Refuse (DatasetError) a dataset recorded on another task than ``task`` (grid, boxes, regime)."""
    if info.task_id != task.task_id:
        grid, boxes = (dict(task.params)[key] for key in ("grid_size", "n_boxes"))
        raise DatasetError(f"dataset {path} holds episodes of {info.task_id}, not of the run's task "
                           f"{task.task_id} ({grid}x{grid} grid, {boxes} boxes): generate one with "
                           f"`sb3-stitch dataset {task.task_id} ...`")


def fill_buffer(buffer: GoalRelabelingReplayBuffer, episodes: Episodes) -> None:
    """Write every episode into the (empty) buffer in one vectorised call."""
    buffer.reset()
    buffer.add_episodes(episodes.observations, episodes.actions, episodes.lengths, episodes.terminated)
