"""The goal-conditioned off-policy base class shared by every algorithm of the paper.

It owns what the algorithms have in common: the space checks, the goal-relabeling replay buffer with
the algorithm's default goal mixture, the training loop (sample, loss, optimizer step, temperature
update, Polyak target update), logging and the save parameters. An algorithm adds only
:meth:`critic_loss` and its policy.
"""

from __future__ import annotations

import inspect
import json
import numbers
import os
import zipfile
from abc import abstractmethod
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq
from stable_baselines3.common.vec_env import VecEnv
from tqdm.auto import tqdm

from sb3_stitch.common.buffers import (GOAL_SOURCES, GoalRelabelingReplayBuffer, GoalReplaySamples,
                                      buffer_size_for)
from sb3_stitch.common.datasets import Episodes, fill_buffer, read_dataset
from sb3_stitch.common.policies import GoalConditionedPolicy
from sb3_stitch.common.spaces import check_goal_observation, check_goal_spaces
from sb3_stitch.config import check_finite, check_values, constructor_parameters
from sb3_stitch.errors import ConfigError, TrainingDivergedError

TEMPERATURE_GOALS = ("random", "fresh_random", "batch")
# Env steps of every env per rollout, as in the paper (100 steps, then a phase of updates).
DEFAULT_TRAIN_FREQ = 100
TARGETS = ("td", "mc")  # the critic targets of the algorithms that have both (GCDQN, C-learning)


class CriticLoss(NamedTuple):
    """What an algorithm's :meth:`~GoalConditionedAlgorithm.critic_loss` returns.

    Attributes
    ----------
    loss : th.Tensor
        The scalar to minimise.
    logs : dict
        Detached scalars to log (averaged over the gradient steps of a ``train`` call).
    random_goal_logits : th.Tensor, optional
        Detached Boltzmann logits (N, n_actions) of batch observations paired with random stored
        goals, when the loss's own forward pass computed them anyway (GCDQN's random relabeled rows,
        C-learning's negatives). The temperature step reuses them rather than paying a forward pass.
    """

    loss: th.Tensor
    logs: dict[str, th.Tensor]
    random_goal_logits: th.Tensor | None = None


def explicit_signature(cls: type) -> type:
    """Give an algorithm class the full signature of its constructor chain.

    The algorithms add a few parameters and forward the rest (``**kwargs``) to
    :class:`GoalConditionedAlgorithm`; with the merged signature ``help(GCDQN)``, ``inspect.signature``
    and IDEs show every parameter with its type and default, as for SB3's ``DQN``. Forwarded
    parameters are keyword-only, which is how the constructors accept them.
    """
    init = next(vars(klass)["__init__"] for klass in cls.__mro__ if "__init__" in vars(klass))
    own = inspect.signature(init).parameters
    cls.__signature__ = inspect.Signature([
        parameter if parameter.name in own and parameter.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD
        else parameter.replace(kind=inspect.Parameter.KEYWORD_ONLY)
        for parameter in constructor_parameters(cls).values()
    ])
    return cls


class GoalConditionedAlgorithm(OffPolicyAlgorithm):
    """Off-policy goal-conditioned RL with hindsight relabeling and a Boltzmann policy.

    Training alternates, as in the paper, between a rollout of ``train_freq`` steps in every env and
    ``gradient_steps`` updates on relabeled batches. Each update also tunes the temperature so the
    policy's entropy on (observation, random goal) pairs approaches ``target_entropy``.

    Parameters (beyond SB3's ``OffPolicyAlgorithm``)
    ----------
    goal_mixture : dict, optional
        Fractions of relabeled goal sources ("future", "random", "next", "env"); the algorithm's
        default (``default_goal_mixture``) when None.
    temperature_goals : {"random", "fresh_random", "batch"}
        Goals paired with the batch observations for the temperature loss. "random" (the paper's
        choice): random stored goals, reusing the loss's own rows with random goals where it has them
        (:attr:`CriticLoss.random_goal_logits`) and drawing fresh ones otherwise; "fresh_random": always
        fresh random goals for every batch observation (one more critic forward per update); "batch":
        the batch's own relabeled goals.
    temperature_batch_size : int, optional
        Observations the entropy is measured on per update: the first rows of the batch (whose rows
        are in random order). None uses the whole batch, as the paper does. CRL and CMD evaluate their
        state-action encoder once per action for it, so on a CPU a sub-batch of 64 nearly doubles
        their update rate; the temperature's Adam step averages the noisier estimate over updates.
    """

    default_goal_mixture: ClassVar[dict[str, float]] = {"future": 0.5, "random": 0.5}
    uses_target_network: ClassVar[bool] = True
    # False for a policy whose logits are already its action distribution (GCBC): alpha stays fixed.
    learns_temperature: ClassVar[bool] = True
    policy: GoalConditionedPolicy
    replay_buffer: GoalRelabelingReplayBuffer

    def __init__(
        self,
        policy: str | type[GoalConditionedPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = DEFAULT_TRAIN_FREQ,
        gradient_steps: int = 100,
        goal_mixture: dict[str, float] | None = None,
        temperature_goals: str = "random",
        temperature_batch_size: int | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if isinstance(policy, str) and policy not in self.policy_aliases:
            raise ConfigError(f"policy must be one of {sorted(self.policy_aliases)} (goal-conditioned dict "
                              f"observations) or a policy class, got {policy!r}")
        for name, value in (("tau", tau), ("gamma", gamma)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigError(f"{name} must be a number, got {value!r}")
        # The CLI's range checks of the same keys (a batch of 0, a train_freq of 0), so the API refuses
        # them before SB3 builds anything rather than at the first rollout or update.
        counts = {"batch_size": batch_size, "buffer_size": buffer_size, "learning_starts": learning_starts,
                  "gradient_steps": gradient_steps}
        if not isinstance(train_freq, TrainFreq):  # SB3's own (n, unit) pair is already checked
            counts["train_freq"] = train_freq
        check_values(counts)
        if temperature_goals not in TEMPERATURE_GOALS:
            raise ValueError(f"temperature_goals must be one of {TEMPERATURE_GOALS}, "
                             f"got {temperature_goals!r}")
        if temperature_batch_size is not None and (
            isinstance(temperature_batch_size, bool) or not isinstance(temperature_batch_size, int)
            or not 1 <= temperature_batch_size <= batch_size
        ):
            raise ValueError(f"temperature_batch_size must be None or an integer in "
                             f"[1, batch_size={batch_size}], got {temperature_batch_size!r}")
        check_finite({"learning_rate": learning_rate, "tau": tau, "gamma": gamma,
                      "goal_mixture": goal_mixture, "policy_kwargs": policy_kwargs,
                      "replay_buffer_kwargs": replay_buffer_kwargs})
        if not callable(learning_rate) and not learning_rate >= 0:  # 0 freezes the critic (tests do)
            raise ConfigError(f"learning_rate must be a finite number >= 0 or a schedule, "
                              f"got {learning_rate!r}")
        if not 0.0 < tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {tau}")
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma}")
        check_device(device)
        if goal_mixture is not None and not isinstance(goal_mixture, Mapping):
            raise ConfigError(f"goal_mixture must map goal sources {list(GOAL_SOURCES)} to fractions, e.g. "
                              f"{{'future': 1.0}}, or be None for the default; got {goal_mixture!r}")
        if env is None and _init_setup_model:  # only load() builds a model without an env
            raise ConfigError("env must be a GoalEnv VecEnv, e.g. envs.make_task('quarters').make_vec_env("
                              "'train', n_envs=64), or a registered BoxMoving id; got None")
        if env is not None:
            # Checked before SB3's own action-space assert, whose bare AssertionError names nothing.
            env = maybe_make_env(env, verbose)
            check_goal_spaces(env.observation_space, env.action_space)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=GoalRelabelingReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            support_multi_env=True,
            supported_action_spaces=(spaces.Discrete,),
        )
        self.goal_mixture = dict(self.default_goal_mixture if goal_mixture is None else goal_mixture)
        self.temperature_goals = temperature_goals
        self.temperature_batch_size = temperature_batch_size
        self.stop_requested = False
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------------------ set-up
    def _setup_model(self) -> None:
        check_goal_spaces(self.observation_space, self.action_space)
        # The buffer is built here (SB3 skips building an existing one) so that the env's reward
        # function reaches it without being stored in replay_buffer_kwargs, which are saved.
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.replay_buffer = self._make_replay_buffer()
        if "target_critic" in constructor_parameters(self.policy_class):
            # Built only where the loss reads it (see uses_target_network).
            self.policy_kwargs = {**self.policy_kwargs, "target_critic": self.uses_target_network}
        super()._setup_model()
        self._create_aliases()

    def _make_replay_buffer(self) -> GoalRelabelingReplayBuffer:
        """An empty buffer of ``buffer_size`` slots with this algorithm's goal mixture and MC returns."""
        compute_reward, goal_key = reward_functions(self.env)
        return GoalRelabelingReplayBuffer(
            self.buffer_size,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_envs=self.n_envs,
            compute_reward=compute_reward,
            goal_key=goal_key,
            **{**self.replay_buffer_kwargs, "goal_mixture": self.goal_mixture, "gamma": self.gamma,
               "compute_mc_returns": self.needs_mc_returns},
        )

    @property
    def needs_mc_returns(self) -> bool:
        """Whether batches need Monte-Carlo returns under the relabeled goal."""
        return False

    def _attach_reward_fn(self) -> None:
        """Give the buffer the env's vectorised reward (and goal key), as HER needs for relabeling."""
        self.replay_buffer.set_reward_fn(*reward_functions(self.env))

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._attach_reward_fn()

    def load_replay_buffer(self, path, truncate_last_traj: bool = True) -> None:
        super().load_replay_buffer(path, truncate_last_traj)
        self._attach_reward_fn()

    # ---------------------------------------------------------------------------- training
    @abstractmethod
    def critic_loss(self, batch: GoalReplaySamples) -> CriticLoss:
        """The algorithm's loss on a relabeled batch, detached scalars to log, and reusable logits."""

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        scheduled = [self.policy.optimizer]
        if self.policy.temperature_lr is None:
            scheduled.append(self.policy.temperature_optimizer)
        self._update_learning_rate(scheduled)
        sums: dict[str, th.Tensor] = {}
        optimizers = [self.policy.optimizer, *([self.policy.temperature_optimizer] if self.learns_temperature
                                               else [])]
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            # One bf16 cast of each weight serves the loss and the temperature's logits (weights change
            # only at the optimizer step, outside the scope).
            with self.policy.shared_weight_casts():
                loss, logs, random_goal_logits = self.critic_loss(batch)
                logs = {**logs, "loss": loss}
                if self.learns_temperature:
                    logs["temperature_loss"] = self.policy.temperature.loss(
                        self._temperature_logits(batch, random_goal_logits))
            # The temperature loss reads detached logits and the critic loss ignores log_alpha, so one
            # backward pass fills the two disjoint parameter sets.
            for optimizer in optimizers:
                optimizer.zero_grad(set_to_none=True)
            (loss + logs["temperature_loss"] if self.learns_temperature else loss).backward()
            for optimizer in optimizers:
                optimizer.step()
            if self.uses_target_network:
                with th.no_grad():
                    th._foreach_lerp_(self._target_params, self._online_params, self.tau)
            for key, value in logs.items():
                sums[key] = sums.get(key, 0.0) + value.detach()
        # The phase's means are read once for the log anyway: checking them costs no extra device sync.
        means = {key: float(value) / max(gradient_steps, 1) for key, value in sums.items()}
        self._check_finite_losses(means, gradient_steps)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/alpha", self.policy.temperature.alpha.item())
        for key, value in means.items():
            self.logger.record(f"train/{key}", value)

    def _check_finite_losses(self, means: dict[str, float], gradient_steps: int) -> None:
        """Stop training when an update phase's mean loss is not finite.

        A NaN or infinite loss (a critic output that overflowed, an unstable learning rate) makes every
        later weight NaN and the policy's argmax action 0 forever; training on would only finish a run
        of NaNs. One NaN or infinite loss makes the phase's mean non-finite, so the mean, which the log
        reads anyway, is the one check of the phase.
        """
        bad = {key: means[key] for key in ("loss", "temperature_loss")
               if key in means and not np.isfinite(means[key])}
        if bad:
            losses = ", ".join(f"{key} {value}" for key, value in bad.items())
            raise TrainingDivergedError(
                f"training diverged: mean {losses} over updates {self._n_updates + 1:,}-"
                f"{self._n_updates + gradient_steps:,} (at env step {self.num_timesteps:,}); the weights "
                f"are no longer finite (lower learning_rate, or check the inputs)")

    def _temperature_logits(self, batch: GoalReplaySamples,
                            random_goal_logits: th.Tensor | None) -> th.Tensor:
        """Detached logits the temperature loss measures the policy's entropy on.

        See ``temperature_goals`` and ``temperature_batch_size``.
        """
        rows = slice(self.temperature_batch_size)  # slice(None): every row
        if self.temperature_goals == "random" and random_goal_logits is not None:
            return random_goal_logits[rows]
        observations = batch.observations["observation"][rows]
        if self.temperature_goals == "batch":
            goals = batch.observations["desired_goal"][rows]
        else:
            goals = self.replay_buffer.sample_goals(len(observations))
        with th.no_grad():
            return self.policy.action_logits(observations, goals)

    def _create_aliases(self) -> None:
        """Cache the parameter lists the Polyak update walks every gradient step."""
        if self.uses_target_network:
            self._online_params = list(self.policy.critic.parameters())
            self._target_params = list(self.policy.critic_target.parameters())

    def predict(self, observation: dict[str, np.ndarray], state=None, episode_start=None,
                deterministic: bool = False):
        """SB3's ``predict``, after checking that ``observation`` is a GoalEnv dict of this model's grids."""
        check_goal_observation(observation, self.observation_space)
        return super().predict(observation, state, episode_start, deterministic)

    # ------------------------------------------------------------------------ stopping safely
    def request_stop(self) -> None:
        """Ask ``learn()`` to return at the next safe point (e.g. from a signal handler).

        The safe point is the start of the next rollout: the last update phase is complete and no env
        step of the new rollout has been taken, so the model, its buffer, the env and the random
        states form a state from which training continues exactly (see
        :mod:`sb3_stitch.common.checkpoints`). Stopping from a callback's ``_on_step`` instead would
        leave a step counted but not stored.
        """
        self.stop_requested = True

    @property
    def stopped_early(self) -> bool:
        """Whether the last ``learn()`` returned at a requested stop, before its total was reached."""
        return self.stop_requested and self.num_timesteps < self._total_timesteps

    def learn(self, total_timesteps: int, callback: MaybeCallback = None, log_interval: int | None = None,
              tb_log_name: str = "run", reset_num_timesteps: bool = True, progress_bar: bool = False):
        """SB3's ``learn``; ``log_interval=None`` (the default here) logs one row per rollout.

        SB3 counts ``log_interval`` in episodes, which with many parallel envs end at nearly every step:
        its default of 4 wrote a log row (and printed a table with ``verbose=1``) about every env step.
        An integer keeps SB3's meaning.
        """
        self._log_each_rollout = log_interval is None
        if isinstance(total_timesteps, bool) or not isinstance(total_timesteps, (int, np.integer)) \
                or total_timesteps < 0:
            raise ValueError(f"total_timesteps must be a non-negative integer, got {total_timesteps!r}")
        self.stop_requested = False
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps,
                             progress_bar)

    # ------------------------------------------------------------------------ offline training
    def load_dataset(self, dataset: str | os.PathLike | Episodes) -> None:
        """Replace the replay buffer by one holding exactly ``dataset`` (a dataset directory or episodes).

        The buffer is rebuilt to the dataset's size (``buffer_size`` follows), with this algorithm's goal
        mixture and, where the loss reads them (:attr:`needs_mc_returns`), Monte-Carlo returns, which the
        buffer computes at sample time from the stored episodes. One vectorised write stores them all.
        """
        if not isinstance(dataset, Episodes):
            dataset = read_dataset(dataset).episodes
        self.buffer_size = buffer_size_for(dataset.lengths, self.n_envs)
        self.replay_buffer = self._make_replay_buffer()
        fill_buffer(self.replay_buffer, dataset)

    def learn_offline(self, n_updates: int, dataset: str | os.PathLike | Episodes | None = None,
                      callback: MaybeCallback = None, log_interval: int | None = None,
                      tb_log_name: str = "offline", reset_num_timesteps: bool = True,
                      progress_bar: bool = False):
        """Train ``n_updates`` gradient updates on a fixed dataset, with no env step.

        The clock is updates: ``num_timesteps`` counts them (and so does ``time/total_timesteps`` in the
        log, ``time/fps`` being updates per second), so callbacks, evaluations and checkpoints are
        scheduled in updates exactly as online runs schedule them in env steps. Updates come in phases of
        ``gradient_steps``, the place of an online rollout: before each phase callbacks see a rollout
        start (the safe point where evaluations, checkpoints and :meth:`request_stop` act), after it one
        ``on_step`` and a rollout end. Frequencies that SB3 callbacks count per env (e.g.
        :class:`~sb3_stitch.common.evaluation.StitchingEvalCallback`'s ``eval_freq``) are in updates
        when the model's env has one env, as in the offline runs of :mod:`sb3_stitch.experiment`.

        Parameters
        ----------
        n_updates : int
            Gradient updates to perform (the total, counted from the current one without
            ``reset_num_timesteps``).
        dataset : path or Episodes, optional
            Loaded into the replay buffer first (:meth:`load_dataset`); None trains on the buffer as it
            is (a resumed run's, or one filled before).
        callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar
            As in :meth:`learn`; ``log_interval=None`` logs one row per phase, an integer every that
            many phases.
        """
        if isinstance(n_updates, bool) or not isinstance(n_updates, (int, np.integer)) or n_updates < 0:
            raise ValueError(f"n_updates must be a non-negative integer, got {n_updates!r}")
        if self.gradient_steps < 1:
            raise ConfigError(f"learn_offline runs updates in phases of gradient_steps, which must be a "
                              f"positive integer, got {self.gradient_steps}")
        if dataset is not None:
            self.load_dataset(dataset)
        if self.replay_buffer.size() == 0:
            raise ValueError("the replay buffer is empty: pass dataset= (a directory written by "
                             "`sb3-stitch dataset`) to learn_offline")
        self.stop_requested = False
        total, callback = self._setup_learn(n_updates, callback, reset_num_timesteps, tb_log_name)
        callback.on_training_start(locals(), globals())
        phases = 0
        with tqdm(total=total, initial=self.num_timesteps, unit="updates", disable=not progress_bar) as bar:
            while self.num_timesteps < total and not self.stop_requested:
                callback.on_rollout_start()  # the safe point, as at an online rollout's start
                updates = min(self.gradient_steps, total - self.num_timesteps)
                self.train(gradient_steps=updates, batch_size=self.batch_size)
                self.num_timesteps += updates
                bar.update(updates)
                phases += 1
                callback.update_locals(locals())
                if not callback.on_step():
                    break
                callback.on_rollout_end()
                if log_interval is None or phases % log_interval == 0:
                    self.dump_logs()
        callback.on_training_end()
        return self

    def dump_logs(self) -> None:
        """SB3's log row, plus ``time/process_start``: the step this process started (or resumed) from.

        SB3's ``time/time_elapsed`` counts from each process's start, so a resumed run's log restarts it
        at 0; the start step marks which rows belong to which process, which the elapsed time alone
        cannot tell when a resume follows an early checkpoint (:func:`analysis.records.training_cost`).
        """
        self.logger.record("time/process_start", self._num_timesteps_at_start, exclude="tensorboard")
        super().dump_logs()

    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, train_freq: TrainFreq, replay_buffer,
                         action_noise=None, learning_starts: int = 0,
                         log_interval: int | None = None) -> RolloutReturn:
        if self.stop_requested:  # the safe point of request_stop()
            return RolloutReturn(0, 0, continue_training=False)
        rollout = super().collect_rollouts(env, callback, train_freq, replay_buffer, action_noise,
                                           learning_starts, log_interval)
        if getattr(self, "_log_each_rollout", False) and rollout.continue_training:
            self.dump_logs()
        return rollout

    # ------------------------------------------------------------------- fast collection path
    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        """Uniform warm-up actions drawn in one call (SB3 samples them one env at a time)."""
        if self.num_timesteps < learning_starts:
            actions = np.random.randint(self.action_space.n, size=n_envs)
            return actions, actions
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def _update_info_buffer(self, infos, dones: np.ndarray | None = None) -> None:
        """Read the infos of ended episodes only: episode stats and success exist only there."""
        if dones is None:
            return super()._update_info_buffer(infos, dones)
        for idx in np.flatnonzero(dones):
            info = infos[idx]
            if info.get("episode") is not None:
                self.ep_info_buffer.extend([info["episode"]])
            if info.get("is_success") is not None:
                self.ep_success_buffer.append(info["is_success"])

    # -------------------------------------------------------------------------- save / load
    @classmethod
    def load(cls, path, env: GymEnv | None = None, device: th.device | str = "auto", custom_objects=None,
             print_system_info: bool = False, force_reset: bool = True, **kwargs):
        """SB3's ``load``, after checking that the file holds a model of this class.

        SB3 would build this class's policy and fail on the other algorithm's weights with a
        ``state_dict`` error that names neither class. Only another sb3-stitch algorithm's policy is
        refused: a custom policy class may live anywhere.
        """
        if isinstance(path, (str, os.PathLike)) and not (Path(path).is_file()
                                                          or Path(f"{os.fspath(path)}.zip").is_file()):
            raise FileNotFoundError(f"{cls.__name__}.load: no model file {path} (nor {path}.zip)")
        saved = saved_policy_module(path) or ""
        expected = cls.policy_aliases["MultiInputPolicy"].__module__
        if saved.startswith("sb3_stitch.") and saved != expected:
            raise ValueError(f"{path} holds a model whose policy comes from {saved}, not a {cls.__name__} "
                             f"model ({expected}): load it with its own class (config.yml's algo_class)")
        return super().load(path, env=env, device=device, custom_objects=custom_objects,
                            print_system_info=print_system_info, force_reset=force_reset, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        # The Polyak aliases are lists of the policy's own parameters: saved, they would store the
        # critic twice more in model.zip (they are rebuilt by _setup_model on load).
        return [*super()._excluded_save_params(), "stop_requested", "_online_params", "_target_params",
                "_log_each_rollout"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer", "policy.temperature_optimizer"], []


def saved_policy_module(path: Any) -> str | None:
    """The module of the policy class a saved model's ``data`` names; None for what it cannot read
    (a file object, a file that is not a zip: SB3's ``load`` reports those)."""
    if not isinstance(path, (str, os.PathLike)):
        return None
    path = Path(path)
    path = path if path.is_file() else path.with_name(f"{path.name}.zip")
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    policy = data.get("policy_class")
    return policy.get("__module__") if isinstance(policy, dict) else None


def check_device(device: th.device | str) -> None:
    """Refuse a CUDA device on a machine without one (SB3 would silently fall back to the CPU)."""
    requested = th.device(device) if not (isinstance(device, str) and device == "auto") else None
    if requested is not None and requested.type == "cuda" and not th.cuda.is_available():
        raise ValueError(f"device={str(device)!r}: CUDA is not available on this machine "
                         f"(use device='cpu', or 'auto' to take a GPU only where there is one)")


def _reward_fn_missing(achieved_goal, desired_goal, info):
    raise RuntimeError("this model has no env to relabel rewards with: pass env= to load() or call set_env()")


def reward_functions(env: VecEnv | None):
    """The env's vectorised ``compute_reward`` and, where it has one, its ``goal_key`` (None otherwise).

    A goal key that cannot key the env's own goals (the box-moving key packs at most 64 cells, so
    grids above 8x8) is dropped: the buffer then relabels through ``compute_reward``, slower but exact.
    """
    if env is None:
        return _reward_fn_missing, None
    compute_reward = getattr(env, "compute_reward", None)
    goal_key = getattr(env, "goal_key", None)
    if compute_reward is None:
        if not env.has_attr("compute_reward"):
            raise ValueError("env must provide a vectorised compute_reward(achieved_goal, desired_goal, "
                             "info), as a GoalEnv does: relabeled goals need their rewards recomputed")
        compute_reward = env.get_attr("compute_reward", indices=[0])[0]
        if env.has_attr("goal_key"):
            goal_key = env.get_attr("goal_key", indices=[0])[0]
    if goal_key is not None:
        space = env.observation_space["achieved_goal"]
        try:
            goal_key(np.zeros((1, *space.shape), dtype=space.dtype))
        except ValueError:
            goal_key = None
    return compute_reward, goal_key
