"""Play the box-moving env from the keyboard (``box-moving-play``), one line of keys at a time.

Useful to get a feel for a configuration (how far the boxes are, what the Quarters filter cuts off)
before training on it. The command loop is :func:`play`, which reads from any iterator of lines and
writes through any callable, so that it is tested without a terminal.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from envs.box_moving import BoxMovingEnv
from envs.codes import Action
from envs.render import grid_to_text
from envs.tasks import REGIMES, SPLITS, make_task, task_from_id
from envs.validation import check_seed

KEYS = {"w": Action.UP, "s": Action.DOWN, "a": Action.LEFT, "d": Action.RIGHT,
        "p": Action.PICK_UP, "o": Action.PUT_DOWN}
HELP = "keys: w up  s down  a left  d right  p pick up  o put down  r reset  q quit (several per line)"


def play(env: BoxMovingEnv, lines: Iterable[str], write: Callable[[str], Any],
         seed: int | None = None) -> int:
    """Run the command loop until ``q`` or the end of ``lines``; return the number of actions taken.

    Every character of a line is one command (whitespace ignored), so ``"ddp"`` walks right twice and
    picks up. An episode that ends (time limit, Quarters filter, success with termination) is reported
    and a new one starts, as a training env would.
    """
    env.reset(seed=seed)
    write(_show(env, "new episode"))
    n_actions = 0
    for line in lines:
        for key in line.strip().lower():
            if key.isspace():
                continue
            if key == "q":
                write(f"bye after {n_actions} actions")
                return n_actions
            if key == "r":
                env.reset()
                write(_show(env, "new episode"))
                continue
            if key not in KEYS:
                write(f"unknown key {key!r}; {HELP}")
                continue
            _, reward, terminated, truncated, info = env.step(KEYS[key])
            n_actions += 1
            status = f"{KEYS[key].name.lower()}: reward {reward:.0f}  success {info['is_success']}"
            write(_show(env, status))
            if terminated or truncated:
                env.reset()
                write(_show(env, f"episode {'solved' if terminated else 'truncated'}; new episode"))
    return n_actions


def _show(env: BoxMovingEnv, status: str) -> str:
    return f"{grid_to_text(env.grid())}\n{status}"


def _stdin_lines(prompt: str = "> ") -> Iterator[str]:
    while True:
        try:
            yield input(prompt)
        except EOFError:
            return


DEFAULT_SIZES = {"grid_size": 4, "n_boxes": 1}


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The env kwargs of the command line: a task's split, or a plain configuration.

    A task id names its grid and boxes, so ``--grid-size`` / ``--n-boxes`` beside one are refused
    rather than silently ignored.
    """
    given = {key: getattr(args, key) for key in DEFAULT_SIZES if getattr(args, key) is not None}
    if args.task is not None and args.task not in REGIMES:
        if given:
            options = " and ".join(f"--{key.replace('_', '-')}" for key in given)
            raise ValueError(f"--task {args.task} is a task id, which names its grid and boxes: {options} "
                             f"cannot change them (give a regime such as --task quarters with them, or "
                             f"another task id)")
        return task_from_id(args.task).env_kwargs(args.split)
    sizes = {**DEFAULT_SIZES, **given}
    if args.task is None:
        return {**sizes, "generator": args.generator}
    return make_task(args.task, **sizes).env_kwargs(args.split)


def _seed(text: str) -> int:
    """``--seed``: a non-negative integer, as the env takes it."""
    try:
        value = int(text)
        check_seed(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    return value


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="box-moving-play", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--grid-size", type=int, default=None,
                        help=f"side of the square grid; None means {DEFAULT_SIZES['grid_size']} (a task id "
                             f"names its own)")
    parser.add_argument("--n-boxes", type=int, default=None,
                        help=f"boxes (and targets) on the grid; None means {DEFAULT_SIZES['n_boxes']} "
                             f"(a task id names its own)")
    parser.add_argument("--generator", choices=["default", "quarters"], default="default",
                        help="start/goal generator: uniform layouts, or the Quarters quarter transfers")
    parser.add_argument("--task", default=None,
                        help=f"a regime ({', '.join(REGIMES)}, with --grid-size/--n-boxes) or a task id "
                             f"such as quarters-g4-b1; overrides --generator")
    parser.add_argument("--split", choices=SPLITS, default="train", help="which split's layouts to play")
    parser.add_argument("--seed", type=_seed, default=None, help="seed of the layouts (None: a fresh one)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        env = BoxMovingEnv(**_env_kwargs(args))
    except ValueError as error:
        print(f"box-moving-play: {error}")
        return 2
    print(BoxMovingEnv.legend())
    print(HELP)
    play(env, _stdin_lines(), print, seed=args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
