"""The batting trial as a Gymnasium environment (core/experiments/batting_env.py): Gymnasium's checker passes with and
without images, the id is registered (and found with no import of batbot at all), an episode of the paper's planner
is `run_trial`'s trial row for row, seeded resets repeat their episodes, a policy's episode ends with a typed outcome,
and the reward is 1 exactly on the step that ends a batted ball."""

import math
import subprocess
import sys

import gymnasium  # (a dependency of batbot: the tests run, never skip)
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

from batbot.core.errors import InputError
from batbot.core.experiments.batting_env import ENV_ID, BattingEnv, draw_throw
from batbot.core.experiments.outcome import Outcome
from batbot.core.experiments.trial import Throw, TrialError, run_trial
from batbot.core.throws.aiming import generate_throws  # noqa: E402
from batbot.core.throws.files import throw_records  # noqa: E402

BATTED_SEED, UNREACHABLE_SEED = 3, 20  # the paper config's planner bats the first, cannot reach the second


@pytest.fixture(scope="module")
def env():
    environment = BattingEnv()
    yield environment
    environment.close()


def run_episode(env, seed: int, policy, options: dict | None = None) -> list[tuple]:
    """(observation, reward, terminated, truncated, info) of every step of one episode; `policy(observation)`."""
    observation, _ = env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    steps = []
    while not steps or not (steps[-1][2] or steps[-1][3]):
        steps.append(env.step(policy(observation)))
        observation = steps[-1][0]
    return steps


def same_row(a: dict, b: dict) -> bool:
    """The same columns in the same order with the same values, NaN equal to NaN."""
    return list(a) == list(b) and all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
                                      for x, y in zip(a.values(), b.values(), strict=True))


# Gymnasium's checker warns, and these warnings fail the checks, but for two by design: the actions are joint angles
# in rad (not a normalised [-1, 1] Box), and an environment made without gymnasium.make has no spec to remake it by.
STRICT_CHECK = [pytest.mark.filterwarnings("ignore:.*symmetric and normalized space"),
                pytest.mark.filterwarnings("ignore:.*alternative render modes"),
                pytest.mark.filterwarnings("error")]  # (innermost: the ignores above it have the last word)


@pytest.mark.parametrize("images", [False, True])
@STRICT_CHECK[0]
@STRICT_CHECK[1]
@STRICT_CHECK[2]
def test_gymnasium_s_checker_passes(images):
    with BattingEnv(images=images) as environment:
        check_env(environment.unwrapped)
        if images:
            n = environment.config.vision.image_size
            observation, _ = environment.reset(seed=1)
            assert observation["images"].shape == (2, n, n) and observation["images"].dtype == np.uint8


@STRICT_CHECK[0]
@STRICT_CHECK[2]
def test_gymnasium_make_finds_the_id_and_its_render_mode():
    environment = gymnasium.make(ENV_ID, render_mode="rgb_array")
    check_env(environment.unwrapped)  # (with its spec: the render mode's own environment is checked too)
    environment.reset(seed=1)
    picture = environment.render()
    assert picture.ndim == 3 and picture.shape[2] == 3 and picture.dtype == np.uint8
    environment.close()


def test_gymnasium_make_imports_the_module_itself_in_a_fresh_interpreter():
    code = ("import gymnasium; env = gymnasium.make('batbot.core.experiments.batting_env:batbot/Batting-v0'); "
            "print(type(env.unwrapped).__name__, env.spec.id)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert done.stdout.split() == ["BattingEnv", ENV_ID]


@pytest.mark.parametrize("seed", [BATTED_SEED, UNREACHABLE_SEED])
def test_an_episode_of_the_planner_is_run_trial_s_trial(env, robot, seed):
    """Action None every step: the row, outcome and contact of run_trial on the same throw, seed and config."""
    steps = run_episode(env, seed, lambda _observation: None)
    info = steps[-1][4]
    expected = run_trial(env.config, robot, draw_throw(env.config, seed), seed)
    assert same_row(info["row"], expected.row)
    assert info["outcome"] is expected.outcome and isinstance(info["outcome"], Outcome)
    assert str(info["outcome"]) == expected.row["outcome"]
    assert len(steps) == round(expected.row["sim_time"] / 1e-3)
    assert info["result"].events == expected.events


def test_a_given_throw_is_run_trial_s_trial_too(env, robot):
    """options["throw"]: throw 2 of a drawn set, its set's id in the row's identity."""
    throw = Throw.from_row(throw_records(generate_throws(env.config.throws, env.config.ball, 3, 11))[2])
    info = run_episode(env, 11, lambda _observation: None, {"throw": throw})[-1][4]
    assert same_row(info["row"], run_trial(env.config, robot, throw, 11).row)
    assert info["row"]["throw_id"] == 2


def test_a_config_in_the_options_runs_its_trials(robot):
    """options["config"]: another generator and estimator (run_trial's row for that config); a config that would change
    the spaces (its image size) is refused."""
    with BattingEnv() as environment:
        ruckig = environment.config.with_fields({"planner.variant": "ruckig", "estimator.kind": "kalman"})
        info = run_episode(environment, BATTED_SEED, lambda _observation: None, {"config": ruckig})[-1][4]
        assert info["row"]["variant"] == "ruckig" and info["row"]["estimator"] == "kalman"
        assert same_row(info["row"], run_trial(ruckig, robot, draw_throw(ruckig, BATTED_SEED), BATTED_SEED).row)
        with pytest.raises(InputError, match="image_size"):
            environment.reset(seed=1, options={"config": ruckig.with_fields({"vision.image_size": 64})})


def test_a_seeded_reset_repeats_its_episode(env):
    """Two episodes of the same seed and the same (seeded) random actions: the same observations, bit for bit; a
    reset without a seed after a seeded one draws the same episode seed each time."""
    first, second = (run_episode(env, 7, lambda _observation: env.action_space.sample()) for _ in range(2))
    assert len(first) == len(second)
    assert all(data_equivalence(a[0], b[0], exact=True) and a[1:4] == b[1:4] for a, b in zip(first, second,
                                                                                             strict=True))
    seeds = []
    for _ in range(2):
        env.reset(seed=7)
        seeds.append(env.reset()[1]["seed"])
    assert seeds[0] == seeds[1] != 7


def test_a_random_policy_s_episode_ends_with_a_typed_outcome_and_is_judged_without_a_plan(env):
    steps = run_episode(env, 4, lambda _observation: env.action_space.sample())
    observation, reward, terminated, truncated, info = steps[-1]
    assert isinstance(info["outcome"], Outcome) and info["row"]["outcome"] == str(info["outcome"])
    assert info["outcome"] is not Outcome.OFF_WINDOW and info["outcome"] is not Outcome.NO_SWING  # no plan judged
    assert terminated != truncated
    assert env.observation_space.contains(observation)


def test_rate_targets_and_a_held_posture(robot):
    """Actions of angles and rates (a (2, 4) Box); the start posture held still misses the ball."""
    with BattingEnv(rates=True) as environment:
        assert environment.action_space.shape == (2, 4)
        environment.reset(seed=1)
        hold = np.stack([environment.trial.planner.q_s.copy(), np.zeros(4)])  # rad, rad/s
        steps = run_episode(environment, 1, lambda _observation: hold)
    assert steps[-1][4]["outcome"] is Outcome.MISS and sum(s[1] for s in steps) == 0.0


@pytest.mark.parametrize("seed", [BATTED_SEED, UNREACHABLE_SEED])
def test_the_reward_is_one_exactly_on_the_step_that_ends_a_batted_ball(env, seed):
    steps = run_episode(env, seed, lambda _observation: None)
    rewards = [s[1] for s in steps]
    assert rewards[:-1] == [0.0] * (len(steps) - 1)
    assert rewards[-1] == (1.0 if steps[-1][4]["outcome"] is Outcome.BATTED else 0.0)
    assert (steps[-1][4]["outcome"] is Outcome.BATTED) == (seed == BATTED_SEED)


def test_a_failed_trial_terminates_with_an_error_outcome_and_row(env, monkeypatch):
    env.reset(seed=1)

    def fail(_action):
        raise TrialError("non-finite state at t = 0.000 s")

    monkeypatch.setattr(env.trial, "step", fail)
    observation, reward, terminated, truncated, info = env.step(None)
    assert (reward, terminated, truncated) == (0.0, True, False) and info["outcome"] is Outcome.ERROR
    assert info["row"]["outcome"] == "error" and info["row"]["error_kind"] == "physics"
    assert env.observation_space.contains(observation)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(None)
