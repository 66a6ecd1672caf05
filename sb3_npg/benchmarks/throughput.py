"""
Training throughput of NPG against the simulator's own speed and against sb3-contrib TRPO.

For each task and VecEnv set-up, with the same number of env steps, measures in one run:
(a) a bare loop of ``vec_env.step`` with random actions, (b) ``NPG("LinearPolicy").learn``,
(c) ``NPG("RFFPolicy").learn``, (d) sb3-contrib ``TRPO("MlpPolicy").learn``; prints env steps per second
and each ratio to (a) and to (g) a plain gymnasium ``env.step`` loop with random actions (no VecEnv, no Monitor),
measured in turns with each candidate, one iteration at a time. For ``dummy:1`` (one env in this process, the path
``NPG(policy, "Hopper-v5")`` builds) the goals of single-process ``learn()`` are printed beside the ratios to (g)
(``SINGLE_GOALS``). With ``--repeats K`` every measurement is repeated and the median ratios printed with their range.

Then measures the share of an iteration that the NPG update itself takes (Fisher products, CG, value fit) on
Humanoid-v5 with a linear policy and 20k samples per iteration, and the time and peak-memory growth of one update on
50k Humanoid samples for the linear and the 500-feature RFF policy.

Parallel sampling (``NPG(n_workers=N)``, ``--worker-setups``): beside a single-process bare loop (a) of the same
run, NPG linear and RFF with ``workers:N`` local worker processes (or ``ray:N`` actors with ``--ray-address``), each
worker owning one of ``N`` env copies (``ray:N`` keeps two copies for any ``N``, so that 1 and 2 actors sample the
same batch): (e) the rollout only (the update switched off) and (f) the whole ``learn()``; steps per second and the
ratio to (a). The workers' start-up (once per ``learn()``) is measured apart and left out of the rates.

    sb3-npg bench throughput                       # full run, about 15 minutes on 2 cores
    sb3-npg bench throughput --steps 4000 --envs Hopper-v5 --setups dummy:1   # quick look
    sb3-npg bench throughput --setups dummy:1 --candidates linear rff --worker-setups --update-iterations 0 \
        --repeats 3 --clock cpu             # single-process learn() against env.step, with the goals, in CPU time
    sb3-npg bench throughput --setups dummy:1 --candidates linear rff --worker-setups --update-iterations 0 \
        --repeats 3 --one-call --steps 49152   # the same, learn() as one call (quiet machine, wall clock)
    sb3-npg bench throughput --setups --worker-setups workers:2 --update-iterations 0   # parallel sampling only
    sb3-npg bench throughput --setups --worker-setups ray:1 ray:2 --ray-address local  # Ray scaling, local head
    sb3-npg bench throughput --setups --update-iterations 0 --steps 65536 --repeats 3  # median of 3, each
                                                                          # against the bare loop measured before it

Absolute numbers drift on shared machines; compare the ratios, which are measured side by side.
"""

import argparse
import os
import resource
import time
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_npg import NPG
from simplepol_envs.vocabulary import non_negative_int, positive_int, vocabulary

BATCH = 4096  # samples per iteration for every algorithm
Clock = Callable[[], float]
#: The goals of parallel sampling on 2 cores: rollout and whole learn() against the single-process bare loop.
GOALS = {"rollout": 1.7, "learn": 1.6}
#: Candidates by their ``--candidates`` key: (label, algorithm, policy).
CANDIDATES = {
    "linear": ("(b) NPG linear", NPG, "LinearPolicy"),
    "rff": ("(c) NPG RFF", NPG, "RFFPolicy"),
    "trpo": ("(d) TRPO MLP", TRPO, "MlpPolicy"),
}
#: The goals of single-process learn() (set-up dummy:1) against the gymnasium env.step loop, per candidate key.
SINGLE_GOALS = {"linear": 0.95, "rff": 0.85}


def make_env(env_id: str, setup: str) -> VecEnv:
    """:param setup: ``dummy:N`` or ``subproc:N``."""
    kind, n_envs = setup.split(":")
    vec_env_cls = SubprocVecEnv if kind == "subproc" else DummyVecEnv
    return make_vec_env(env_id, n_envs=int(n_envs), seed=0, vec_env_cls=vec_env_cls)


def vec_env_steps(env: VecEnv, steps: int) -> int:
    """Step ``env`` with random actions about ``steps`` times (whole steps of every copy); :return: the steps."""
    n_iterations = max(steps // env.num_envs, 1)
    for _ in range(n_iterations):
        env.step(np.stack([env.action_space.sample() for _ in range(env.num_envs)]))
    return n_iterations * env.num_envs


def gymnasium_steps(env: gym.Env, steps: int) -> int:
    """Step ``env`` with random actions ``steps`` times, resetting it at episode ends; :return: the steps."""
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps


def bare_loop(env: VecEnv, steps: int, clock: Clock = time.perf_counter) -> float:
    """:return: env steps per second of ``vec_env.step`` with random actions."""
    env.reset()
    start = clock()
    done = vec_env_steps(env, steps)
    return done / (clock() - start)


def gymnasium_loop(env_id: str, steps: int, clock: Clock = time.perf_counter) -> float:
    """:return: env steps per second of a gymnasium ``env.step`` loop (no VecEnv, no Monitor), random actions."""
    env = gym.make(env_id)
    env.reset(seed=0)
    start = clock()
    done = gymnasium_steps(env, steps)
    rate = done / (clock() - start)
    env.close()
    return rate


def interleaved_rates(
    env_id: str, setup: str, algo: type[OnPolicyAlgorithm], policy: str, steps: int, clock: Clock
) -> tuple[float, float, float]:
    """
    Measure (a), (g) and ``learn()`` in turns, one iteration of ``learn()`` (``BATCH`` env steps, the update
    included) and as many steps of each loop at a time, so that a slow minute of a shared machine slows all three
    alike; ``learn()`` goes on from one turn to the next (``reset_num_timesteps=False``), as one long call would.

    :param steps: env steps of each, at least one iteration
    :return: env steps per second of (a) the bare ``vec_env.step`` loop, (g) the gymnasium ``env.step`` loop and
        ``learn()``
    """
    n_steps = max(BATCH // int(setup.split(":")[1]), 1)
    bare_env, gymnasium_env = make_env(env_id, setup), gym.make(env_id)
    bare_env.reset()
    gymnasium_env.reset(seed=0)
    model = algo(policy, make_env(env_id, setup), n_steps=n_steps, seed=0)
    iteration = n_steps * bare_env.num_envs
    seconds, done = np.zeros(3), np.zeros(3)
    for turn in range(max(steps // iteration, 1)):
        start = clock()
        done[0] += vec_env_steps(bare_env, iteration)
        middle = clock()
        done[1] += gymnasium_steps(gymnasium_env, iteration)
        end = clock()
        before = model.num_timesteps
        model.learn(iteration, reset_num_timesteps=turn == 0)
        seconds += [middle - start, end - middle, clock() - end]
        done[2] += model.num_timesteps - before if turn else model.num_timesteps
    for env in (bare_env, gymnasium_env, model.get_env()):
        if env is not None:
            env.close()
    bare, raw, rate = done / seconds
    return float(bare), float(raw), float(rate)


def one_call_rates(
    env_id: str, setup: str, algo: type[OnPolicyAlgorithm], policy: str, steps: int, clock: Clock
) -> tuple[float, float, float]:
    """
    Measure ``learn(steps)`` as one call, between two measurements of each loop (a) and (g) of half as many steps
    (before and after it): what NPG's value fit, which runs in a background thread while the next batch is sampled
    and is waited for when ``learn`` returns, needs to be measured at all. Steadier on a quiet machine only.

    :param steps: env steps of ``learn()`` (at least a few iterations of ``BATCH`` samples)
    :return: env steps per second of (a), (g) and ``learn()``
    """
    n_steps = max(BATCH // int(setup.split(":")[1]), 1)
    bare_env, gymnasium_env = make_env(env_id, setup), gym.make(env_id)
    bare_env.reset()
    gymnasium_env.reset(seed=0)
    model = algo(policy, make_env(env_id, setup), n_steps=n_steps, seed=0)
    loop_seconds, loop_steps = np.zeros(2), np.zeros(2)

    def loops() -> None:
        start = clock()
        loop_steps[0] += vec_env_steps(bare_env, steps // 2)
        middle = clock()
        loop_steps[1] += gymnasium_steps(gymnasium_env, steps // 2)
        loop_seconds[:] += [middle - start, clock() - middle]

    loops()
    start = clock()
    model.learn(steps)
    learn_seconds = clock() - start
    loops()
    for env in (bare_env, gymnasium_env, model.get_env()):
        if env is not None:
            env.close()
    bare, raw = loop_steps / loop_seconds
    return float(bare), float(raw), model.num_timesteps / learn_seconds


def single_process(
    envs: list[str],
    setups: list[str],
    candidates: list[str],
    steps: int,
    repeats: int,
    clock: Clock,
    one_call: bool = False,
) -> None:
    """
    Print each candidate's ``learn()`` rate and its ratios to (a) the bare ``vec_env.step`` loop and to (g) the
    gymnasium ``env.step`` loop, measured in turns with it (:func:`interleaved_rates`); with ``repeats > 1`` the
    medians over the repeats, with their range. For ``dummy:1`` the goal of the ratio to (g) is printed beside it
    (``SINGLE_GOALS``).

    :param clock: wall time (``time.perf_counter``) or this process's CPU time (``time.process_time``: steadier on a
        machine that other jobs load; it counts NPG's value-fit thread too, so it gives the work, not the speed)
    :param one_call: measure ``learn()`` as one call between the loops (:func:`one_call_rates`) instead of in turns
    """
    measure = one_call_rates if one_call else interleaved_rates
    print(f"{'env':12s} {'setup':10s} {'what':16s} {'steps/s':>9s} {'to (a)':>7s} {'to env.step':>12s}")
    for env_id in envs:
        for setup in setups:
            ratios: dict[str, list[tuple[float, float]]] = {}
            for _ in range(repeats):
                for key in candidates:
                    name, algo, policy = CANDIDATES[key]
                    bare, raw, rate = measure(env_id, setup, algo, policy, steps, clock)
                    ratios.setdefault(key, []).append((rate / bare, rate / raw))
                    rows = [(setup, "(a) bare step", bare), ("gymnasium", "(g) env.step", raw), (setup, name, rate)]
                    for where, what, value in rows:
                        print(
                            f"{env_id:12s} {where:10s} {what:16s} {value:9.0f} {value / bare:7.2f} {value / raw:12.2f}",
                            flush=True,
                        )
            print(f"{env_id} {setup}: median ratios over {repeats} repeat(s) (min-max)")
            for key, pairs in ratios.items():
                to_bare = float(np.median([pair[0] for pair in pairs]))
                to_raw_values = [pair[1] for pair in pairs]
                to_raw = float(np.median(to_raw_values))
                spread = f"({min(to_raw_values):.2f}-{max(to_raw_values):.2f})"
                goal = SINGLE_GOALS.get(key) if setup == "dummy:1" else None
                verdict = "" if goal is None else f"goal >= {goal}: {'yes' if to_raw >= goal else 'NO'}"
                print(
                    f"{env_id:12s} {setup:10s} {CANDIDATES[key][0]:16s} to (a) {to_bare:5.2f}  "
                    f"to env.step {to_raw:5.2f} {spread:11s}  {verdict}",
                    flush=True,
                )
            if "linear" in ratios and "trpo" in ratios:
                speed_up = np.median([a[0] for a in ratios["linear"]]) / np.median([t[0] for t in ratios["trpo"]])
                print(f"{env_id:12s} {setup:10s} {'NPG/TRPO':16s} {speed_up:5.2f}  (linear NPG speed-up over TRPO)")


def parallel_rate(
    env_id: str, policy: str, setup: str, steps: int, rollout_only: bool, ray_address: str | None
) -> tuple[float, float]:
    """
    :param setup: ``workers:N`` (local processes) or ``ray:N`` (Ray actors)
    :param rollout_only: switch the update off (sampling, value and log-likelihood evaluation, GAE only)
    :return: (env steps per second of ``learn()`` with started workers, seconds the workers took to start)
    """
    kind, n_workers = setup.split(":")
    n_envs = 2 if kind == "ray" else int(n_workers)
    sampler_kwargs = {"ray_address": ray_address} if kind == "ray" else {}
    env = make_vec_env(env_id, n_envs=n_envs, seed=0)
    model = NPG(policy, env, n_steps=BATCH // n_envs, seed=0, n_workers=int(n_workers), sampler_kwargs=sampler_kwargs)
    if rollout_only:
        model.train = lambda: None  # type: ignore[method-assign]
    start = time.perf_counter()
    model.start_sampler()
    startup = time.perf_counter() - start
    start = time.perf_counter()
    model.learn(steps)
    rate = model.num_timesteps / (time.perf_counter() - start)
    env.close()
    return rate, startup


def parallel_sampling(envs: list[str], setups: list[str], steps: int, ray_address: str | None, repeats: int) -> None:
    """
    Print (e) rollout and (f) learn() rates with workers, and their ratios to a single-process bare loop (a).

    Each rate is divided by a bare loop measured just before it, and with ``repeats > 1`` the whole sequence is
    repeated and the median ratio printed with its range: on a shared 2-core machine the bare loop alone drifts by
    tens of percent from one minute to the next, so one pair of measurements says little. The medians are also given
    against a gymnasium ``env.step`` loop measured with the bare loop (column "to env.step"): the bare loop (a) steps
    SB3's ``DummyVecEnv`` and ``Monitor``, whose per-step copies the workers do not make.
    """
    if any(setup.startswith("ray:") for setup in setups):
        if ray_address is None:
            raise SystemExit("ray:N setups need --ray-address (an existing cluster's HOST:PORT, or 'local')")
        if ray_address == "local":
            import ray

            ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    print(f"\n{'env':12s} {'setup':10s} {'what':26s} {'steps/s':>9s} {'ratio to (a)':>12s}  goal")
    for env_id in envs:
        ratios: dict[tuple[str, str], list[tuple[float, float]]] = {}
        for _ in range(repeats):
            for setup in setups:
                for policy in ("LinearPolicy", "RFFPolicy"):
                    for what, rollout_only in (("rollout", True), ("learn", False)):
                        env = make_env(env_id, "dummy:1")
                        bare = bare_loop(env, steps)
                        env.close()
                        raw = gymnasium_loop(env_id, steps)
                        rate, startup = parallel_rate(env_id, policy, setup, steps, rollout_only, ray_address)
                        label = f"({'e' if rollout_only else 'f'}) {policy[:-6]} {what}"
                        ratios.setdefault((setup, label), []).append((rate / bare, rate / raw))
                        print(
                            f"{env_id:12s} {'dummy:1':10s} {'(a) bare step':26s} {bare:9.0f} {1.0:12.2f}\n"
                            f"{env_id:12s} {'gymnasium':10s} {'env.step':26s} {raw:9.0f} {raw / bare:12.2f}\n"
                            f"{env_id:12s} {setup:10s} {label:26s} {rate:9.0f} {rate / bare:12.2f}"
                            f"  (start-up {startup:.1f} s)",
                            flush=True,
                        )
        print(f"{env_id}: median ratio to (a) over {repeats} repeat(s) (min-max), and to the gymnasium env.step loop")
        for (setup, label), pairs in ratios.items():
            values = [to_bare for to_bare, _ in pairs]
            median = float(np.median(values))
            to_raw = float(np.median([to_raw for _, to_raw in pairs]))
            goal = GOALS[label.split()[-1]]
            verdict = f">= {goal}: {'yes' if median >= goal else 'NO'}" if setup == "workers:2" else ""
            spread = f"({min(values):.2f}-{max(values):.2f})"
            print(
                f"{env_id:12s} {setup:10s} {label:26s} {median:9.2f} {spread:>12s}  {verdict:12s}"
                f"  to env.step: {to_raw:.2f}"
            )


def update_share(env_id: str, samples_per_iteration: int, iterations: int) -> tuple[float, float]:
    """:return: (seconds per NPG update, share of the whole iteration) for NPG-linear."""
    model = NPG("LinearPolicy", make_vec_env(env_id, n_envs=1, seed=0), n_steps=samples_per_iteration, seed=0)
    update_seconds = []
    train = model.train

    def timed_train() -> None:
        start = time.perf_counter()
        train()
        update_seconds.append(time.perf_counter() - start)

    model.train = timed_train
    start = time.perf_counter()
    model.learn(samples_per_iteration * iterations)
    total = time.perf_counter() - start
    return float(np.mean(update_seconds)), sum(update_seconds) / total


def update_memory(env_id: str, policy: str, n_samples: int) -> tuple[float, float]:
    """
    One NPG update on a synthetic batch of ``n_samples`` (random observations, actions and returns; no env steps).

    :return: (seconds, growth of the peak resident memory in MiB) of building the batch and the update
    """
    model = NPG(policy, make_vec_env(env_id, n_envs=1, seed=0), n_steps=n_samples, seed=0)
    model.set_logger(configure(None, []))
    buffer, rng = model.rollout_buffer, np.random.default_rng(0)
    buffer.observations[:] = rng.normal(size=buffer.observations.shape)
    buffer.actions[:] = rng.normal(size=buffer.actions.shape)
    buffer.returns[:] = rng.normal(size=buffer.returns.shape)
    buffer.advantages[:] = rng.normal(size=buffer.advantages.shape)
    buffer.full = True
    if policy == "RFFPolicy":
        model.policy.fit_bandwidth(th.as_tensor(buffer.observations[:2000, 0]))
    peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    model.train()
    seconds = time.perf_counter() - start
    peak_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return seconds, (peak_after - peak_before) / 1024


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg bench throughput``"""
    common = vocabulary(
        envs={"default": ["Hopper-v5", "Humanoid-v5"]}, steps={"default": 16384, "help": "env steps per measurement"}
    )
    parser = argparse.ArgumentParser(
        prog="sb3-npg bench throughput",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[common],
    )
    parser.add_argument(
        "--setups", nargs="*", default=["dummy:1", "dummy:8", "subproc:2", "subproc:8"], help="VecEnvs (none: skip)"
    )
    parser.add_argument(
        "--candidates", nargs="+", choices=list(CANDIDATES), default=list(CANDIDATES), help="what learns per set-up"
    )
    parser.add_argument(
        "--clock",
        choices=["wall", "cpu"],
        default="wall",
        help="single-process table: wall time, or this process's CPU time (steadier on a loaded machine; the "
        "parallel-sampling table always uses wall time, its workers being other processes)",
    )
    parser.add_argument(
        "--one-call",
        action="store_true",
        help="single-process table: learn() as one call between the loops, not one iteration at a time in turns "
        "(the value fit that overlaps the next rollout is only seen so; use on a quiet machine)",
    )
    parser.add_argument(
        "--update-samples", type=positive_int, default=20_000, help="samples per iteration, update share"
    )
    parser.add_argument("--update-iterations", type=non_negative_int, default=3, help="0: skip the update measurements")
    parser.add_argument(
        "--worker-setups", nargs="*", default=["workers:2"], help="parallel sampling: workers:N, ray:N (none: skip)"
    )
    parser.add_argument("--ray-address", default=None, help="Ray cluster for ray:N setups, or 'local' (a local head)")
    parser.add_argument(
        "--repeats", type=positive_int, default=1, help="repeat every measurement, print median ratios (min-max)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run the benchmark.

    :param argv: its flags (``None``: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.clock == "cpu" and any(setup.startswith("subproc:") for setup in args.setups):
        parser.error("--clock cpu counts this process only: not for subproc:N set-ups, whose envs step elsewhere")
    th.set_num_threads(1)

    if args.setups:
        clock = time.process_time if args.clock == "cpu" else time.perf_counter
        single_process(args.envs, args.setups, args.candidates, args.steps, args.repeats, clock, args.one_call)

    if args.worker_setups:
        parallel_sampling(args.envs, args.worker_setups, args.steps, args.ray_address, args.repeats)

    if args.update_iterations == 0:
        return
    for policy in ("LinearPolicy", "RFFPolicy"):
        seconds, peak_mib = update_memory("Humanoid-v5", policy, 50_000)
        print(f"Humanoid-v5 {policy} update on 50k samples: {seconds:.2f} s, peak memory +{peak_mib:.0f} MiB")

    seconds, share = update_share("Humanoid-v5", args.update_samples, args.update_iterations)
    print(
        f"Humanoid-v5 NPG-linear update with {args.update_samples} samples: {seconds:.3f} s per update, "
        f"{100 * share:.1f}% of the iteration"
    )


if __name__ == "__main__":
    main()
