"""
What a shipped policy is measured by: its mean-action return on the registered env (:func:`episode_figures`), the
short :class:`~sb3_npg.pretrained.catalog.Check` a fresh install repeats (:func:`check_tolerance` states how close
a new measurement must come), on the Diverse tasks with lying starts the get-up figures of
``python -m simplepol_envs.getup`` (:func:`getup_figures`) and on the Diverse tasks whose body can turn the
turn-back of Figure 5's turn test (:func:`turn_figures`); both need the ``plots`` extra.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

import simplepol_envs
from sb3_npg.pretrained.catalog import Check, CheckFigures, Evaluation, GetUp, TurnBack

#: Episodes of the evaluation (seeds 0, 1, ...), of the check (the evaluation's first seeds) and lying (and as many
#: standing) starts of the get-up figures, as ``python -m simplepol_envs.getup`` runs by default.
EVALUATION_EPISODES = 20
CHECK_EPISODES = 3
GETUP_EPISODES = 20
#: The windows of the check. Whole 1000-step episodes are chaotic for many policies (whether a Hopper or Walker
#: gets up in time, and all that follows, flips under noise at float32 resolution on its observations), and so are
#: some policies' first steps (HalfCheetah's fall onto its feet, an Ant's first contacts), which whole episodes
#: average out. So the check takes whichever window, of these and whole episodes, gives the tightest tolerance
#: (:func:`choose_check`); the catalog records the window each shipped policy's check takes.
#: 200 steps: 1.6 s of the Hopper and Walker, long enough to get up from a lying start and hop.
CHECK_STEPS = 200
#: 50 steps: a Humanoid that falls after about 90 steps, a Walker whose get-up at 1-1.6 s flips under the noise.
SHORT_CHECK_STEPS = 50
#: 20 steps: 0.4 s of an Ant, whose contacts make even 50 steps chaotic.
SHORTEST_CHECK_STEPS = 20
#: Seconds a lying start has to get up (``simplepol_envs.getup``'s default).
GETUP_WITHIN = 2.0
#: The configuration whose policies get the get-up figures and the turn-back (and a filmstrip in the gallery).
GETUP_CONFIGURATION = "Diverse"
#: The turn-back as the Diverse Ant's results measured it (docs/results): 5 episodes per angle, reset seeds 10000,
#: 10001, ... (not the evaluation's, so that the figures compare with those results), turned by +-pi/2 at 2 s: the
#: largest turn of Figure 5, the one the goal names (after a heading change of +-pi/2 the policy turns back).
TURN_EPISODES = 5
TURN_SEED = 10000
TURN_ANGLE = math.pi / 2
TURN_TIME = 2.0
#: The configuration the turn is measured on: the stock start facing +x, so that only the turn changes the heading.
TURN_CONFIGURATION = "Peaked"
#: The check's tolerance comes from the returns of :data:`CHECK_REPEATS` runs of the check with Gaussian noise of
#: this standard deviation, relative to each raw observation's magnitude, on the observations: float32's resolution
#: (the spacing of float32 numbers near x is about 2**-23 |x|), how much a platform's last bits may move them. It is
#: relative so that an observation that is exactly 0 (an Ant's contact forces while a body touches nothing, 78 of
#: Ant-v5's 105) stays 0, as it does on any platform; noise of a fixed size there, amplified by the normalization
#: of a dimension that is almost always 0, made even an Ant's first 10 steps chaotic.
CHECK_NOISE = 2.0**-23
CHECK_REPEATS = 4
#: The smallest relative tolerance of a check.
MIN_REL_TOL = 0.01


def episode_figures(
    model: Any,
    env_id: str,
    seeds: Iterable[int],
    noise: float = 0.0,
    noise_seed: int = 0,
    steps: int | None = None,
) -> CheckFigures:
    """
    Run one episode of the registered env per seed, with mean actions on raw observations.

    :param model: any object with SB3's ``predict(obs, deterministic=...)``
    :param env_id: the gymnasium id
    :param seeds: the reset seed of each episode
    :param noise: standard deviation of Gaussian noise added to each observation the model sees, relative to the
        magnitude of each of its entries (0: none)
    :param noise_seed: seed of that noise
    :param steps: stop each episode after this many steps (``None``: when it ends)
    :return: the return of each episode (of its first ``steps`` steps) and the mean square of its actions, clipped
        to the action space as the env applies them
    """
    if steps is not None and not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps must be an integer >= 1 or None, got {steps!r}")
    env = simplepol_envs.make(env_id)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(noise_seed)
    returns, energies = [], []
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            total, energy, done, step = 0.0, 0.0, False, 0
            while not done and (steps is None or step < steps):
                seen = obs + noise * np.abs(obs) * rng.standard_normal(np.shape(obs)) if noise else obs
                action, _ = model.predict(seen, deterministic=True)
                energy += float(np.mean(np.square(np.clip(action, low, high))))
                obs, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                done, step = terminated or truncated, step + 1
            returns.append(total)
            energies.append(energy / max(step, 1))
    finally:
        env.close()
    return CheckFigures(tuple(returns), tuple(energies))


def run_check(model: Any, env_id: str, check: Check) -> CheckFigures:
    """
    :param model: the model
    :param env_id: the env id of its entry
    :param check: the entry's check
    :return: the return and action energy of each of the check's episodes (their first ``check.steps`` steps) now;
        ``check.accepts`` tells whether they are within its tolerance
    """
    return episode_figures(model, env_id, check.seeds, steps=check.steps)


def _round_up(value: float, digits: int = 2) -> float:
    """:return: ``value`` rounded up to ``digits`` significant digits"""
    scale = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    return round(math.ceil(round(value / scale, 9)) * scale, 12)


def check_tolerance(model: Any, env_id: str, check: Check) -> float:
    """
    The relative tolerance of a check: twice the largest :meth:`~sb3_npg.pretrained.catalog.Check.deviation` of its
    figures under :data:`CHECK_NOISE` on the observations in :data:`CHECK_REPEATS` runs, at least
    :data:`MIN_REL_TOL`, rounded up to two significant digits.

    :param model: the model
    :param env_id: the env id
    :param check: the check, its figures measured without noise (its ``rel_tol`` is not used)
    :return: the tolerance
    """
    deviations = [
        check.deviation(episode_figures(model, env_id, check.seeds, CHECK_NOISE, repeat, steps=check.steps))
        for repeat in range(CHECK_REPEATS)
    ]
    return _round_up(max(MIN_REL_TOL, 2.0 * max(deviations)))


def _diverse_task(env_id: str) -> str | None:
    """:return: the task of a :data:`GETUP_CONFIGURATION` ``simplepol_envs`` id, ``None`` for any other id"""
    try:
        task, configuration = simplepol_envs.split_env_id(env_id)
    except ValueError:
        return None
    return task if configuration == GETUP_CONFIGURATION else None


def has_getup(env_id: str) -> bool:
    """
    :param env_id: a gymnasium id
    :return: whether its policies get the get-up figures: the :data:`GETUP_CONFIGURATION` of a task with lying starts
    """
    if _diverse_task(env_id) is None:
        return False
    from simplepol_envs.getup import make_env

    try:
        make_env(env_id, "lying").close()
    except ValueError:
        return False
    return True


def getup_figures(model: Any, env_id: str, episodes: int = GETUP_EPISODES, seed: int = 0) -> GetUp | None:
    """
    :param model: the model
    :param env_id: the env id
    :param episodes: lying starts, and as many standing ones
    :param seed: seed of the first of each
    :return: the get-up figures (:func:`simplepol_envs.getup.evaluate_getup`, mean actions), or ``None`` when
        :func:`has_getup` says the env has none
    """
    if not has_getup(env_id):
        return None
    from simplepol_envs.getup import evaluate_getup, summarize

    summary = summarize(evaluate_getup(model, env_id, n_episodes=episodes, within=GETUP_WITHIN, seed=seed))
    figures = {name: float(summary[name]) for name in ("up_share", "time_to_up", "speed_after_up", "speed_standing")}
    return GetUp(episodes=episodes, seed=seed, within=GETUP_WITHIN, ratio=float(summary["ratio"]), **figures)


def has_turn(env_id: str) -> bool:
    """
    :param env_id: a gymnasium id
    :return: whether its policies get the turn-back: the :data:`GETUP_CONFIGURATION` of a task whose body can turn
        (:func:`simplepol_envs.perturbations.can_turn`)
    """
    task = _diverse_task(env_id)
    if task is None:
        return False
    from simplepol_envs.perturbations import can_turn

    env = simplepol_envs.make(simplepol_envs.env_id(task, TURN_CONFIGURATION))
    try:
        return can_turn(env)
    finally:
        env.close()


def turn_figures(model: Any, env_id: str, episodes: int = TURN_EPISODES, seed: int = TURN_SEED) -> TurnBack | None:
    """
    :param model: the model
    :param env_id: the env id (a Diverse one)
    :param episodes: episodes per angle (0, :data:`TURN_ANGLE` and its opposite)
    :param seed: seed of the first reset of each angle
    :return: the turn-back (:func:`simplepol_envs.robustness.evaluate_robustness` on the task's
        :data:`TURN_CONFIGURATION`, mean actions; its ratio NaN when the policy does not go forward unturned), or
        ``None`` when :func:`has_turn` says the env has none
    """
    if not has_turn(env_id):
        return None
    from simplepol_envs.robustness import evaluate_robustness

    task, _ = simplepol_envs.split_env_id(env_id)
    rows = evaluate_robustness(
        model,
        simplepol_envs.env_id(task, TURN_CONFIGURATION),
        magnitudes=(0.0, TURN_ANGLE, -TURN_ANGLE),
        perturbation="turn",
        n_episodes=episodes,
        perturb_time=TURN_TIME,
        seed=seed,
    )
    unturned = float(rows.loc[rows["magnitude"] == 0.0, "distance"].mean())
    turned = float(rows.loc[rows["magnitude"] != 0.0, "distance"].mean())
    # A share of the unturned distance means something only for a policy that goes forward unturned.
    ratio = turned / unturned if unturned > 0 else math.nan
    return TurnBack(episodes, seed, TURN_ANGLE, distance_unturned=unturned, distance_turned=turned, ratio=ratio)


def check_windows(env_id: str) -> tuple[int, ...]:
    """
    :param env_id: the env id
    :return: the windows a check may take: :data:`SHORTEST_CHECK_STEPS`, :data:`SHORT_CHECK_STEPS`,
        :data:`CHECK_STEPS` and the env's whole episodes (its time limit), when longer
    """
    env = simplepol_envs.make(env_id)
    try:
        limit = env.spec.max_episode_steps if env.spec is not None else None
    finally:
        env.close()
    windows = (SHORTEST_CHECK_STEPS, SHORT_CHECK_STEPS, CHECK_STEPS)
    return (*windows, limit) if limit is not None and limit > CHECK_STEPS else windows


def choose_check(model: Any, env_id: str, episodes: int, seed: int, windows: Sequence[int]) -> Check:
    """
    Measure a check over each window and keep the one with the tightest tolerance (the longer of equal ones, which
    checks more of the behaviour): the window that tells this policy's actions apart best from the noise of the
    platform's last bits.

    :param model: the model
    :param env_id: the env id
    :param episodes: episodes of the check (reset seeds ``seed``, ``seed + 1``, ...)
    :param seed: seed of the first reset
    :param windows: the steps of each episode that count, one candidate each
    :return: the check, with its figures and :func:`check_tolerance`
    """
    checks = []
    for steps in sorted(windows):
        figures = episode_figures(model, env_id, range(seed, seed + episodes), steps=steps)
        unchecked = Check(episodes, seed, steps, figures.returns, figures.action_energies, rel_tol=0.0)
        checks.append(dataclasses.replace(unchecked, rel_tol=check_tolerance(model, env_id, unchecked)))
    return min(reversed(checks), key=lambda check: check.rel_tol)  # min keeps the first: the longest of equal ones


def measure(
    model: Any,
    env_id: str,
    episodes: int = EVALUATION_EPISODES,
    check_episodes: int = CHECK_EPISODES,
    getup_episodes: int = GETUP_EPISODES,
    seed: int = 0,
    check_steps: int | None = None,
    turn_episodes: int = TURN_EPISODES,
) -> tuple[Evaluation, Check, GetUp | None, TurnBack | None]:
    """
    Every figure of a catalog entry.

    :param model: the model, loaded from the zip that is shipped
    :param env_id: the env id
    :param episodes: episodes of the evaluation
    :param check_episodes: episodes of the check (reset with the evaluation's first seeds)
    :param getup_episodes: lying and standing starts of the get-up figures
    :param seed: seed of the first reset of each
    :param check_steps: steps of each episode of the check (``None``: :func:`choose_check` picks them)
    :param turn_episodes: episodes per angle of the turn-back (reset with seeds from :data:`TURN_SEED`)
    :return: the evaluation, the check, the get-up figures and the turn-back (each ``None`` where :func:`has_getup`
        or :func:`has_turn` says so)
    """
    for name, value in (
        ("episodes", episodes),
        ("check_episodes", check_episodes),
        ("getup_episodes", getup_episodes),
        ("turn_episodes", turn_episodes),
    ):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if check_steps is not None and not (isinstance(check_steps, int) and check_steps >= 1):
        raise ValueError(f"check_steps must be an integer >= 1 or None, got {check_steps!r}")
    returns = episode_figures(model, env_id, range(seed, seed + episodes)).returns
    evaluation = Evaluation(episodes, seed, float(np.mean(returns)), float(np.std(returns)))
    windows = (check_steps,) if check_steps is not None else check_windows(env_id)
    check = choose_check(model, env_id, check_episodes, seed, windows)
    getup = getup_figures(model, env_id, getup_episodes, seed)
    return evaluation, check, getup, turn_figures(model, env_id, turn_episodes)
