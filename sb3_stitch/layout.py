"""The file names of a run directory (docs/run_layout.md), each defined here once with one meaning.

Writers (the experiment layer, the checkpoints, the run state, the logger, the support tracker) and
readers (:mod:`sb3_stitch.runs`, the sweep, :mod:`analysis`) import the names from here, so that a
name such as "the state file" cannot mean ``run_state.json`` in one module and ``state.pkl`` in
another. The module imports nothing, so any module of the package can use it.
"""

from __future__ import annotations

# <run_dir>/
CONFIG_FILE = "config.yml"  # the fully resolved run config
MODEL_FILE = "model.zip"  # an SB3 model: the run's final (or latest) one, and the checkpoint's
EVALUATIONS_FILE = "evaluations.csv"  # the tidy stitching evaluations
PROGRESS_FILE = "progress.csv"  # SB3's logger CSV
TENSORBOARD_DIR = "tb"  # tensorboard events of the same scalars
SUPPORT_FILE = "train_support.npz"  # the SupportIndex of the training rollouts
RUN_STATE_FILE = "run_state.json"  # running / interrupted / failed / complete
CHECKPOINT_DIR = "checkpoint"  # what resuming continues from

# <run_dir>/checkpoint/
BUFFER_FILE = "replay_buffer.pkl"  # the replay buffer with its sampler's generator
CHECKPOINT_STATE_FILE = "state.pkl"  # random states, training VecEnv, the callbacks' states
MANIFEST_FILE = "manifest.json"  # sizes and SHA-256 of the files above, written last
CHECKPOINT_FILES = (MODEL_FILE, BUFFER_FILE, CHECKPOINT_STATE_FILE)
