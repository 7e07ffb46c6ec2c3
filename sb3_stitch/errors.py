"""The errors sb3-stitch raises on input it cannot use, so that scripts can catch them by kind.

Each subclasses the built-in error it replaces (a ``ConfigError`` is a ``ValueError``), so code written
against the built-in errors keeps working. Every message names the parameter, file or key at fault
and what is allowed.

- :class:`ConfigError`: a config file, section, key, value or command-line option;
- :class:`SpecError`: a sweep spec (a ``ConfigError``);
- :class:`CheckpointError`: a checkpoint that is missing, incomplete, corrupt or does not match its run;
- :class:`DatasetError`: an offline dataset that is missing, not ours, or of another task (a
  ``ConfigError``);
- :class:`TaskError`: a task id or task parameters (defined in :mod:`envs`, the bottom layer);
- :class:`TrainingDivergedError`: a loss that became non-finite during training (a
  ``FloatingPointError``).
"""

from __future__ import annotations

from envs.validation import TaskError


class ConfigError(ValueError):
    """A config file, section, key or value that cannot be used (the message names it)."""


class SpecError(ConfigError):
    """A sweep spec that cannot be run (the message names the key)."""


class DatasetError(ConfigError):
    """An offline dataset directory that is missing, malformed, or recorded on another task."""


class CheckpointError(ValueError):
    """A checkpoint directory that is missing, incomplete, corrupt or does not match its manifest."""


class TrainingDivergedError(FloatingPointError):
    """Training produced a non-finite loss: the run stops rather than finish with NaN weights."""


__all__ = ["CheckpointError", "ConfigError", "DatasetError", "SpecError", "TaskError",
           "TrainingDivergedError"]
