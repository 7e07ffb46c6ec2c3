"""Argument checks shared by every layer (envs, sb3_stitch, analysis).

They live in the bottom package so that a count or a size is refused in the same words, with the same
rules, wherever a user passes it.
"""
from numbers import Integral


class TaskError(ValueError):
    """A task id or task parameters that name no task of the benchmark (the message says what is allowed)."""


def check_positive_int(**values: object) -> None:
    """Raise ValueError naming the first argument that is not a positive integer.

    Python and numpy integers pass. Bools (integers to Python), floats and strings do not, so ``True``
    or ``2.5`` is refused before it is used as 1 or truncated somewhere down the line.

    Parameters
    ----------
    **values
        Each argument's name and value, in the order they should be reported.
    """
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


def check_seed(seed: object, name: str = "seed") -> None:
    """Raise ValueError unless ``seed`` is None or a non-negative integer (what numpy's generators take).

    The command lines add an upper bound of 2**32 - 1 (:func:`sb3_stitch.argtypes.seed_int`), where SB3
    seeds numpy's legacy generator with the training seed.
    """
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0):
        raise ValueError(f"{name} must be None or a non-negative integer, got {seed!r}")
