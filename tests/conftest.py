"""Shared test set-up.

Tests run in parallel processes (``pytest -n 2`` on 2 cores); torch's default of one intra-op thread
per core would oversubscribe the machine, and its spinning OpenMP workers then slow small updates by
an order of magnitude, so every test process uses one torch thread.
"""

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import VecEnv

torch.set_num_threads(1)

GOLDEN = Path(__file__).resolve().parent / "data" / "box_moving_golden.npz"

# Plain asserts in the shared algorithm helpers should explain their failures as the tests' own do; the
# hook must be registered before the module is first imported.
pytest.register_assert_rewrite("algo_fixtures")


@pytest.fixture(scope="session", autouse=True)
def sb3_log_folder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """SB3's log folder for every ``learn()`` without a logger, inside pytest's temporary directory.

    SB3 otherwise makes a ``SB3-<date>`` folder in the system temp directory for each such call and never
    removes it; pytest prunes its own. Set in the environment, so CLI subprocesses inherit it too.
    """
    folder = tmp_path_factory.mktemp("sb3-logs")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SB3_LOGDIR", str(folder))
        yield folder


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--device", default="cpu",
                     help="torch device of the tests marked device_sensitive (bench/gpu_check.py: cuda)")


@pytest.fixture
def device(request: pytest.FixtureRequest) -> str:
    """The torch device the device-sensitive tests run on (``pytest --device cuda``)."""
    name = request.config.getoption("--device")
    if name != "cpu" and (torch.device(name).type != "cuda" or not torch.cuda.is_available()):
        pytest.fail(f"--device {name}: only cpu, or cuda on a machine with a CUDA device, can run the tests")
    return name


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Re-pin one torch thread for a test (the CLI's ``--num-threads`` may have changed it in this worker).

    The algorithm tests' tensors are tiny, so more threads would only oversubscribe the cores.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def env() -> VecEnv:
    """Two training envs of the tiny 3x3 task, shared by the algorithm tests of one module."""
    from algo_fixtures import tiny_task  # here, not at the top, so that the rewrite hook above applies

    return tiny_task().make_vec_env("train", n_envs=2, seed=0)


@pytest.fixture(scope="session")
def golden() -> dict[str, np.ndarray]:
    """The episodes recorded from the paper's environment (``tests/data/README.md``), read once.

    They ship with the tests, so a missing file means a broken checkout: the tests that need it fail.
    """
    if not GOLDEN.is_file():
        pytest.fail(f"golden file {GOLDEN} is missing: it ships with the tests (tests/data/)")
    with np.load(GOLDEN) as data:
        return {key: data[key] for key in data.files}
