"""Natural Policy Gradient (Rajeswaran, Lowrey, Todorov, Kakade 2017), an SB3 ``OnPolicyAlgorithm``."""

import copy
import inspect
import math
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance
from torch.func import functional_call
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from sb3_npg.collection import SegmentOnPolicyAlgorithm
from sb3_npg.hyperparameters import (
    HYPERPARAMETER_RULES,
    LEARN_RULES,
    check_env_given,
    check_hyperparameters,
    check_load_arguments,
    check_observation_normalization,
    is_int,
    saved_hyperparameters,
    scheduled_delta,
)
from sb3_npg.model_files import check_model_file, check_saved_policy
from sb3_npg.natural_gradient import (
    backtracking_line_search,
    gaussian_kl,
    gradient_agreement,
    natural_gradient_step,
    surrogate_and_kl,
)
from sb3_npg.policies import LOG_STD_INIT_RANGE, POLICY_ALIASES, NPGPolicy
from sb3_npg.sampling import check_worker_envs

SelfNPG = TypeVar("SelfNPG", bound="NPG")


class NPG(SegmentOnPolicyAlgorithm):
    """
    Natural Policy Gradient with a normalized step (Rajeswaran et al. 2017, Algorithm 1).

    Each iteration: collect ``n_steps * n_envs`` samples with the stochastic policy; compute GAE advantages
    with the value function fitted on the previous iteration's data; take one natural-gradient step
    ``theta += sqrt(delta / g^T F^-1 g) F^-1 g`` with ``F`` the empirical Fisher (eq. 4) and ``F^-1 g`` from
    conjugate gradient; then fit the value function on this iteration's returns.

    Value function default: an MLP (``value_function="mlp"`` in ``policy_kwargs``) regressing standardized returns,
    because it learned faster than the paper's quadratic least-squares baseline on Hopper-v5
    (``python benchmarks/value_function.py``; the figures are in docs/results). The quadratic one is kept
    (``value_function="quadratic"``) for comparison.

    Linear and RFF policies roll out in NumPy (no PyTorch call per environment step); values and
    log-likelihoods are computed for the whole batch at the end of the rollout.

    :param policy: ``"LinearPolicy"``, ``"RFFPolicy"``, ``"MlpPolicy"`` or an :class:`NPGPolicy` subclass
    :param env: the environment (a Gym env, a VecEnv or a registered id)
    :param learning_rate: learning rate of the MLP value function's optimizer (float or schedule)
    :param n_steps: steps per environment per iteration (the batch is ``n_steps * n_envs`` samples). The default,
        16384, is 16 episodes of a 1000-step task that never terminates (the ``Simple*-v0`` tasks), enough starting
        states per batch for the diverse-start tasks; the shipped configs use 4096 on the stock tasks
    :param gamma: discount factor. The default 0.99 (TRPO's in rl-zoo; the authors' code: 0.995) is a shorter
        horizon with lower-variance advantages: on the Diverse Hopper it got every seed up
    :param gae_lambda: GAE lambda. The default 0.95 (TRPO's in rl-zoo; the paper: 0.97), with ``gamma``
    :param delta: normalized step size, ``dtheta^T F dtheta = delta``. The default 0.1 is twice the paper's 0.05
        (the shipped zoo configs keep 0.05): steps of twice the KL, for the default 16384-sample batches, whose
        gradients are estimated well enough to support them, so that a poor early policy (sitting, on the Diverse
        Hopper) is left within the budget; or a schedule, as SB3's learning rates: a function of the remaining
        progress (1 at the start of ``learn``, 0 at its end) that returns the iteration's delta (logged as
        ``train/delta``), such as SB3's ``LinearSchedule(0.05, 0.0, 1.0)`` (the zoo: ``delta: lin_0.05``)
    :param cg_max_steps: conjugate gradient iterations for ``F^-1 g``; 0 gives the normalized vanilla
        gradient (the paper's REINFORCE curve, Fig. 4b)
    :param cg_damping: damping added to the Fisher's diagonal (the authors' code: 1e-4)
    :param fisher: ``"empirical"`` (default, the paper's eq. 4: the mean outer product of the sampled actions'
        scores) or ``"analytic"`` (the Gaussian's expected Fisher, the KL Hessian that TRPO uses: no action noise in
        the metric; the gradient is the same)
    :param fixed_step_size: if set, take the fixed step ``theta += fixed_step_size * F^-1 g`` (Appendix A)
        instead of the normalized one
    :param line_search_max_iter: 0 (default, the paper's algorithm): apply the step as computed. ``N > 0``: check it
        as TRPO does, trying the fractions ``1, 0.8, ..., 0.8^(N-1)`` of the step and applying the first that
        improves the importance-weighted surrogate ``mean(A * pi_new / pi_old)`` with a mean KL of at most
        ``delta``; if none does, the step is skipped (``train/skipped_steps``)
    :param normalize_advantage: standardize advantages in each batch (as the authors' code does)
    :param n_critic_updates: epochs of MLP value-function regression per iteration
    :param batch_size: minibatch size of the value-function regression
    :param vf_ridge: relative ridge coefficient of the quadratic least-squares value function
    :param n_workers: sampling workers (see "Parallel sampling" below); 1 (default): the rollout runs in this process
    :param sampler_kwargs: ``ray_address`` (a Ray cluster: the workers run there as actors; with it even one worker
        is remote) and ``timeout`` (seconds a worker may take to start or to return one batch, default 600; then
        the training stops with an error)
    :param rollout_buffer_class: the buffer class (SB3's ``RolloutBuffer`` by default, or a subclass of it, as TRPO
        takes one). NPG fills its arrays for the whole batch at once (``observations``, ``actions``, ``rewards``,
        ``episode_starts``, ``values``, ``log_probs``), not step by step through ``add``, then calls its
        ``compute_returns_and_advantage`` (SB3's own, or a faster float32-identical one unless the class overrides it)
    :param rollout_buffer_kwargs: keyword arguments of the buffer class
    :param stats_window_size: window of the rollout logging, in episodes
    :param tensorboard_log: TensorBoard log folder (None: no logging)
    :param policy_kwargs: keyword arguments of the policy (``log_std_init``, ``value_function``,
        ``n_features``, ``bandwidth``, ``net_arch``, ``normalize_observations``, ...). ``normalize_observations``
        defaults to True unless the env normalizes observations itself (``VecNormalize`` with ``norm_obs``): the
        policy then keeps running observation statistics, updated from every batch and saved in its zip, so that
        ``NPG.load(path).predict(raw_observation)`` acts as trained with no second file
    :param verbose: 0 silent, 1 info, 2 debug
    :param seed: random seed; two runs with the same seed give the same result
    :param device: PyTorch device; the CPU is fastest for these small models
    :param monitor_wrapper: wrap the env in a ``Monitor`` (episode statistics)
    :param _init_setup_model: build the network at creation

    Parallel sampling (``n_workers > 1`` or a ``ray_address``): the workers sample the batch, the main process stores
    and replays it, as :class:`~sb3_npg.collection.SegmentOnPolicyAlgorithm` describes. A seed and a worker count fix
    the result (locally and on Ray); another worker count gives other numbers.

    In one process the value function is fitted in a background thread while the next batch is sampled (PyTorch's
    and MuJoCo's kernels release the GIL, so the fit runs on another core). It is waited for before that batch's
    values are computed, before the model's parameters are read or set (``save``, ``get_parameters``,
    ``set_parameters``, so a ``CheckpointCallback`` saves the fitted value function), and when ``learn`` returns;
    a callback that reads ``policy.value_net`` during a rollout may see it mid-fit. The fit's minibatch orders are
    drawn before it starts, so a seed gives the same numbers as a fit in line; its ``train/value_loss`` is logged
    with the next batch's rollout, in the same log line as before.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = POLICY_ALIASES  # type: ignore[assignment]
    policy: NPGPolicy

    def __init__(
        self,
        policy: str | type[NPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        n_steps: int = 16384,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        delta: float | Schedule = 0.1,
        cg_max_steps: int = 10,
        cg_damping: float = 1e-4,
        fisher: str = "empirical",
        fixed_step_size: float | None = None,
        line_search_max_iter: int = 0,
        normalize_advantage: bool = True,
        n_critic_updates: int = 5,
        batch_size: int = 256,
        vf_ridge: float = 1e-5,
        n_workers: int = 1,
        sampler_kwargs: dict[str, Any] | None = None,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        monitor_wrapper: bool = True,
        _init_setup_model: bool = True,
    ) -> None:
        if not (isinstance(policy, str) or (isinstance(policy, type) and issubclass(policy, NPGPolicy))):
            raise ValueError(
                f"NPG: policy must be one of {sorted(self.policy_aliases)} or an NPGPolicy subclass, got {policy!r}"
            )
        arguments = locals()
        check_hyperparameters({name: arguments[name] for name in HYPERPARAMETER_RULES})
        check_env_given(env, _init_setup_model)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=0.0,
            vf_coef=0.0,
            max_grad_norm=0.0,
            use_sde=False,
            sde_sample_freq=-1,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            device=device,
            seed=seed,
            monitor_wrapper=monitor_wrapper,
            n_workers=n_workers,
            sampler_kwargs=sampler_kwargs,
            _init_setup_model=False,
            # Checked below with a ValueError instead of SB3's assertion.
            supported_action_spaces=None,
        )
        if isinstance(self.policy_kwargs, dict) and "normalize_observations" not in self.policy_kwargs:
            # The policy normalizes its own inputs (saved with it), unless the env already does (VecNormalize).
            env_normalizes = self._vec_normalize_env is not None and self._vec_normalize_env.norm_obs
            self.policy_kwargs = {**self.policy_kwargs, "normalize_observations": not env_normalizes}
        check_observation_normalization(self.policy_kwargs.get("normalize_observations") is True, self.env)
        self.delta = delta
        self.cg_max_steps = cg_max_steps
        self.cg_damping = cg_damping
        self.fisher = fisher
        self.fixed_step_size = fixed_step_size
        self.line_search_max_iter = line_search_max_iter
        self.normalize_advantage = normalize_advantage
        self.n_critic_updates = n_critic_updates
        self.batch_size = batch_size
        self.vf_ridge = vf_ridge
        self._value_fitter: ThreadPoolExecutor | None = None
        self._pending_value_fit: Future[float] | None = None
        self.n_skipped_steps = 0
        self._warned_log_std = False  # warned that a step left the log-std's bound (once per model)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if not isinstance(self.action_space, spaces.Box):
            raise ValueError(
                f"NPG supports only continuous (gymnasium.spaces.Box) action spaces, got {self.action_space}"
            )
        if not isinstance(self.observation_space, spaces.Box):
            raise ValueError(f"NPG supports only Box observation spaces, got {self.observation_space}")
        if self.env is not None and self.n_steps * self.env.num_envs < 2:
            raise ValueError(
                f"n_steps * n_envs = {self.n_steps} * {self.env.num_envs} gives fewer than 2 samples per "
                "iteration: advantages cannot be normalized nor a value function fitted"
            )
        super()._setup_model()
        if not isinstance(self.policy, NPGPolicy):
            raise ValueError(f"NPG needs an NPGPolicy ({', '.join(self.policy_aliases)}), got {type(self.policy)}")
        if self.parallel_sampling and self.env is not None:
            check_worker_envs(self.env, self.n_workers)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_value_fitter", "_pending_value_fit", "_warned_log_std"]

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``, refusing a ``VecNormalize(norm_obs=True)`` env for a policy that normalizes itself."""
        check_observation_normalization(self.policy.normalize_observations, env)
        super().set_env(env, force_reset=force_reset)

    # -- the update ---------------------------------------------------------------------------------------------

    def train(self) -> None:
        """One natural-gradient step of the policy, then the value function fitted on this batch."""
        if self.non_finite.drop_batch(self.rollout_buffer, self.logger):  # see sb3_npg.sanitize
            return
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        batch = next(self.rollout_buffer.get(batch_size=None))
        observations, actions, returns = batch.observations, batch.actions, batch.returns
        advantages = batch.advantages
        if self.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

        self._policy_step(observations, actions, advantages)
        if not self._batch_in_statistics:
            self.policy.update_observation_statistics(
                self.rollout_buffer.observations.reshape(observations.shape[0], -1)
            )
            self._batch_in_statistics = True
        if self._workers.idle and self.num_timesteps < self._total_timesteps:
            # The next batch needs only the new policy: the workers sample it while the value function is fitted.
            self._submit_rollout(self.n_steps)
        fit_value_function = self.policy.value_fit(
            observations, returns, self.vf_ridge, self.n_critic_updates, self.batch_size
        )

        self._n_updates += 1
        self.logger.record(
            "train/explained_variance",
            explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()),
        )
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if self.parallel_sampling:
            self.logger.record("train/value_loss", fit_value_function())
        else:  # fitted while this process samples the next batch (see the class docstring)
            if self._value_fitter is None:
                self._value_fitter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="npg-value-fit")
            self._pending_value_fit = self._value_fitter.submit(fit_value_function)

    def _policy_step(self, observations: th.Tensor, actions: th.Tensor, advantages: th.Tensor) -> None:
        actor = self.policy.actor
        with th.no_grad():
            features = self.policy.actor_inputs(observations)
            old_mean, old_log_std = actor(features)
        params = {name: param.detach() for name, param in actor.named_parameters()}
        fisher = actor.fisher_products(features, actions, self.fisher, self.cg_damping)
        gradient = fisher.transpose_product(advantages / fisher.n_samples)
        agreement = gradient_agreement(fisher, advantages, gradient)
        if agreement is not None:
            self.logger.record("train/grad_agreement", agreement)
        delta = scheduled_delta(self.delta, self._current_progress_remaining)
        step = natural_gradient_step(fisher, gradient, delta, self.cg_max_steps, self.fixed_step_size)
        if self.line_search_max_iter > 0 and not step.skipped:
            # TRPO's check of the step: the first fraction that improves the surrogate within the trust region.
            def mean_and_log_std(params: dict[str, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
                return functional_call(actor, params, (features,))

            test = surrogate_and_kl(mean_and_log_std, params, step.update, actions, advantages, old_mean, old_log_std)
            fraction = backtracking_line_search(test, delta, self.line_search_max_iter)
            self.logger.record("train/line_search_fraction", 0.0 if fraction is None else fraction)
            if fraction is None:
                step.skipped, step.reason = True, "no fraction of the step improved the surrogate in the trust region"
            else:
                step.step_size *= fraction

        old_vector = parameters_to_vector(actor.parameters()).detach()
        new_vector = old_vector + step.update
        if not step.skipped and not bool(th.isfinite(new_vector).all()):
            step.skipped, step.reason = True, "non-finite parameters after the step"
        if step.skipped:
            self.n_skipped_steps += 1
            if self.verbose >= 1:
                print(f"NPG: skipped the policy step ({step.reason}); parameters left unchanged")
        else:
            vector_to_parameters(new_vector, actor.parameters())
            if self.policy.clamp_log_std() and not self._warned_log_std:
                self._warned_log_std = True
                name = "delta" if self.fixed_step_size is None else "fixed_step_size"
                warnings.warn(
                    f"NPG: a policy step took actor.log_std outside {list(LOG_STD_INIT_RANGE)}, the bound NPG.load "
                    f"accepts; it is clamped into it (a smaller {name} than {getattr(self, name)!r} takes smaller "
                    "steps)",
                    stacklevel=2,
                )

        with th.no_grad():
            new_mean, new_log_std = actor(features)
            kl = gaussian_kl(old_mean, old_log_std, new_mean, new_log_std).mean().item()
        self.logger.record("train/kl", kl)
        self.logger.record("train/delta", delta)
        self.logger.record("train/step_size", 0.0 if step.skipped else step.step_size)
        self.logger.record("train/grad_norm", step.gradient.norm().item())
        self.logger.record("train/natural_grad_norm", step.direction.norm().item())
        self.logger.record("train/std", th.exp(actor.log_std).mean().item())
        self.logger.record("train/skipped_steps", self.n_skipped_steps)

    def finish_value_fit(self) -> None:
        """Wait for the value fit running in the background, if any, log its loss and raise what it raised."""
        pending, self._pending_value_fit = self._pending_value_fit, None
        if pending is not None:
            self.logger.record("train/value_loss", pending.result())

    def learn(
        self: SelfNPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "NPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfNPG:
        """
        SB3's ``learn``, with ``total_timesteps`` checked first.

        :param total_timesteps: env steps to train for, a positive integer (an integral float such as ``1e6`` is
            accepted); it is rounded up to whole iterations of ``n_steps * n_envs`` samples
        :param callback: SB3 callback(s) called at every step
        :param log_interval: iterations between two logs
        :param tb_log_name: name of the TensorBoard run
        :param reset_num_timesteps: start the step count (and the TensorBoard run) anew
        :param progress_bar: show a progress bar (tqdm and rich)
        :return: the trained model
        """
        integral_float = isinstance(total_timesteps, float) and math.isfinite(total_timesteps)
        if integral_float and total_timesteps.is_integer():
            total_timesteps = int(total_timesteps)
        if not (is_int(total_timesteps) and total_timesteps >= 1):
            raise ValueError(f"NPG.learn: total_timesteps must be a positive integer, got {total_timesteps!r}")
        check_hyperparameters({"log_interval": log_interval, "callback": callback}, LEARN_RULES, "NPG.learn")
        try:
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            try:
                self.finish_value_fit()
            finally:
                self._stop_value_fitter()
                self.close_sampler()

    def _stop_value_fitter(self) -> None:
        if self._value_fitter is not None:
            fitter, self._value_fitter = self._value_fitter, None
            fitter.shutdown(wait=True)

    # -- checks of what load and set_parameters set -----------------------------------------------------------

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfNPG],
        path: str | Path | Any,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfNPG:
        """
        SB3's ``load``, then the hyperparameter checks of the constructor (``custom_objects`` and ``kwargs``
        bypass it), with a ``ValueError`` naming a truncated or damaged model file.

        :param path: the saved model (zip)
        :param env: the env to run the model in (a registered id is made, as the constructor makes it)
        :param device: PyTorch device
        :param custom_objects: saved attributes to replace
        :param print_system_info: print the system info of the save and of this machine
        :param force_reset: reset the env before the next ``learn``
        :param kwargs: attributes to set on the loaded model
        :return: the model
        """
        check_model_file(path)
        settable = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env", "_init_setup_model"}
        unknown = sorted(set(kwargs) - settable)
        if unknown:
            raise ValueError(f"NPG.load: unknown keyword argument(s) {unknown}; known: {sorted(settable)}")
        check_load_arguments(device, {**(custom_objects or {}), **kwargs})
        if isinstance(env, str):  # a registered id, made as the constructor makes it
            env = maybe_make_env(env, verbose=0)
        try:
            model = super().load(
                path,
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        except FileNotFoundError:
            raise
        except Exception as error:  # a damaged member (data, policy.pth) surfaces as any of pickle/json/torch errors
            raise ValueError(f"NPG.load: cannot read the model in {path}: {type(error).__name__}: {error}") from error
        check_hyperparameters(saved_hyperparameters(model))
        check_observation_normalization(model.policy.normalize_observations, model.env)
        return model

    def get_parameters(self) -> dict[str, dict]:
        """SB3's ``get_parameters`` (what ``save`` writes), once a value fit running in the background has ended."""
        self.finish_value_fit()
        return super().get_parameters()

    def set_parameters(
        self,
        load_path_or_dict: str | dict[str, dict],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """
        SB3's ``set_parameters``, refusing non-finite policy or value-function weights (the previous ones are kept).

        :param load_path_or_dict: a saved model (zip) or the dict of :meth:`get_parameters`
        :param exact_match: every module's parameters must be given
        :param device: PyTorch device
        """
        check_model_file(load_path_or_dict)
        self.finish_value_fit()
        previous = copy.deepcopy(self.get_parameters())  # the state dicts share the live tensors
        try:
            super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)
        except (RuntimeError, ValueError, KeyError):  # torch may have copied some tensors before it raised
            super().set_parameters(previous, exact_match=True, device=device)
            check_saved_policy(load_path_or_dict, type(self.policy), "NPG.set_parameters")
            raise
        problems = self.policy.state_problems()
        if problems:
            super().set_parameters(previous, exact_match=True, device=device)
            raise ValueError(f"NPG.set_parameters: {'; '.join(problems)}; parameters left unchanged")
