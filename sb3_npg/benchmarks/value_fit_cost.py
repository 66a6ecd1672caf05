"""
What NPG's value fit costs against the simulator's own step, and whether a thread can hide it.

For each task, with NPG's defaults (``n_steps`` samples per iteration, ``n_critic_updates`` epochs of minibatches of
``batch_size`` on the default value MLP and its Adam), measures in one process and one torch thread:
(a) a plain gymnasium ``env.step`` loop with random actions for one iteration's samples, (b) the value fit of one
iteration (``sb3_npg.value_functions.fit_regression`` on that many samples), (c) both at once, the fit in a Python
thread while the loop steps (the only way to overlap them inside one process). Prints seconds, the fit's share of the
loop, the ceiling that the fit alone puts on single-process ``learn()`` against the loop (a / (a + b)), and what the
thread gains ((a + b) / c; 1.0 means no gain). Each measurement is repeated ``--repeats`` times and the median
printed; the three are taken in turns, so a slow minute of a shared machine slows them alike.

Why a thread: PyTorch and MuJoCo release the GIL inside their kernels, so the fit's arithmetic could run on the
second core while the env steps; what the thread cannot avoid is the GIL for the Python around each minibatch and
each step, which this measures.

    sb3-npg bench value_fit_cost                          # Hopper-v5 and Humanoid-v5, 3 repeats
    sb3-npg bench value_fit_cost --envs Hopper-v5 --repeats 1
"""

import argparse
import statistics
import threading
import time
from collections.abc import Sequence

import gymnasium as gym
import torch as th

from sb3_npg import NPG
from sb3_npg.benchmarks.throughput import gymnasium_steps  # the same env.step loop as throughput
from sb3_npg.value_functions import fit_regression
from simplepol_envs.vocabulary import positive_int, vocabulary


def measure(env_id: str, repeats: int) -> dict[str, float]:
    """
    :param env_id: the gymnasium task
    :param repeats: measurements of each quantity (the median is returned)
    :return: median seconds of ``loop``, ``fit`` and ``both`` (overlapped), and the batch size ``samples``
    """
    model = NPG("LinearPolicy", env_id, seed=0)
    samples = model.n_steps * model.n_envs
    policy = model.policy
    observations = th.randn(samples, *model.observation_space.shape)
    returns = 100.0 * th.randn(samples)

    def fit() -> None:
        fit_regression(
            policy.value_net, policy.optimizer, observations, returns, model.n_critic_updates, model.batch_size
        )

    env = gym.make(env_id)
    env.reset(seed=0)
    seconds: dict[str, list[float]] = {"loop": [], "fit": [], "both": []}
    for _ in range(repeats):
        start = time.perf_counter()
        gymnasium_steps(env, samples)
        seconds["loop"].append(time.perf_counter() - start)
        start = time.perf_counter()
        fit()
        seconds["fit"].append(time.perf_counter() - start)
        start = time.perf_counter()
        thread = threading.Thread(target=fit)
        thread.start()
        gymnasium_steps(env, samples)
        thread.join()
        seconds["both"].append(time.perf_counter() - start)
    env.close()
    return {"samples": samples, **{key: statistics.median(values) for key, values in seconds.items()}}


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``sb3-npg bench value_fit_cost``"""
    parser = argparse.ArgumentParser(
        prog="sb3-npg bench value_fit_cost",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[vocabulary(envs={"default": ["Hopper-v5", "Humanoid-v5"]})],
    )
    parser.add_argument(
        "--repeats", type=positive_int, default=3, help="measurements of each quantity (median printed)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    Run the benchmark.

    :param argv: its flags (``None``: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    print(
        f"{'env':12} {'samples':>7} {'(a) loop s':>10} {'(b) fit s':>9} {'b/a':>5} {'a/(a+b)':>7} {'(c) both s':>10} "
        f"{'thread gain (a+b)/c':>19}"
    )
    for env_id in args.envs:
        m = measure(env_id, args.repeats)
        loop, fit, both = m["loop"], m["fit"], m["both"]
        print(
            f"{env_id:12} {m['samples']:7d} {loop:10.2f} {fit:9.2f} {fit / loop:5.2f} {loop / (loop + fit):7.2f} "
            f"{both:10.2f} {(loop + fit) / both:19.2f}"
        )


if __name__ == "__main__":
    main()
