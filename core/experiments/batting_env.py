"""The batting trial as a Gymnasium environment: `BattingEnv`, registered as "batbot/Batting-v0".

Importing this module registers the id, so `gymnasium.make("batbot/Batting-v0")` works after it; with no import at
all, `gymnasium.make("batbot.core.experiments.batting_env:batbot/Batting-v0")` imports it itself (Gymnasium 1.x has
no plugin entry points to register through). Only this module imports Gymnasium (a dependency of batbot).

One step is one 1 ms tick of the trial (core/experiments/stepping.py, `Trial.step`): the cameras, the estimator, the
planner, the PD servo toward the step's joint targets, the physics.

Action: the servo's joint targets for the 4 arm joints, a Box within the limits profile's stops: 4 angles q_d (rad),
which the PD servo holds (desired rates 0); or, with `rates=True`, a (2, 4) Box of angles q_d (rad) and rates qd_d
(rad/s, within ± the profile's velocity limits), the PD law's two inputs. An action outside the Box is clipped into it.
`None` (not a member of the Box) lets the paper's planner (HybridPlanner) act: an episode whose every action is None
is `run_trial`'s trial, row for row. The planner runs every tick either way; a trial with any action is judged as the
arm's (outcome.py `classify_unplanned`: no swing window) and ends once its first contact is over or the ball is past.

Observation (a Dict; no NaN: what is not known is zeros with its flag 0; values are clipped to finite bounds, which
only a failed trial's state reaches):
    t              (1,) s      the time of the state, since release
    q, qd          (4,) rad, rad/s   the arm's measured joint angles and rates
    measured       0/1         the cameras delivered a triangulated ball position this tick
    ball_measured  (3,) m      that position (world frame)
    estimate       0/1         the estimator predicts the ball's crossing of the hitting plane
    confident      0/1         ... confidently enough for the planner to act on
    hit_point      (3,) m      the predicted crossing (x: the plane)
    hit_velocity   (3,) m/s    the ball's predicted velocity there
    time_to_hit    (1,) s      the predicted time until the crossing
    hit_sigma      (3,) m      the prediction's 1-sigma (x: 0)
    images         (2, N, N) uint8, with `images=True`: both cameras' last images (N = vision.image_size)

Reward: 1.0 on the step that ends the trial with a batted ball (Outcome.BATTED), else 0.0.
Termination: `terminated` when the trial has decided (its end condition holds, or it failed: Outcome.ERROR);
`truncated` when it reaches its time limit (MAX_TRIAL_TIME) undecided. Either way `info` then carries "outcome" (the
typed Outcome), "row" (the trial's result row, as `run_trial` gives it; an error row for a failed trial) and "result"
(the TrialOutcome: contact, events) or "error" (the TrialError). Every step's info has "t" (s) and "phase" (the
planner's Phase).

reset(seed, options): options may carry "throw" (a Throw) and "config" (an ExperimentConfig of the same robot profile
and image size); without a throw, the throw is the one `batbot simulate --n 1 --seed <seed>` runs, and the trial's
noise comes from the same seed. A reset without a seed draws one from the environment's generator.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces

from ..config import ExperimentConfig, load_config
from ..errors import InputError
from ..planning.generators import TICK
from ..throws.aiming import generate_throws
from ..throws.files import throw_records
from .outcome import Outcome
from .stepping import MAX_TRIAL_TIME, Tick, Trial, TrialError
from .trial_inputs import Throw

ENV_ID = "batbot/Batting-v0"
ENTRY_POINT = "batbot.core.experiments.batting_env:BattingEnv"

# The observation's bounds (clipped to: a trial's states stay far inside them)
ANGLE_BOUND = 2.0 * math.pi  # rad
RATE_BOUND = 100.0  # rad/s
POSITION_BOUND = 10.0  # m
SPEED_BOUND = 100.0  # m/s
TIME_BOUND = 10.0  # s
MAX_SEED = 2**31  # a drawn episode seed is below it


def draw_throw(config: ExperimentConfig, seed: int) -> Throw:
    """The throw `batbot simulate --n 1 --seed <seed>` runs: the first throw drawn from `seed` with the config's
    throw distributions (core/throws/aiming.py), with its set's id."""
    return Throw.from_row(throw_records(generate_throws(config.throws, config.ball, 1, int(seed)))[0])


def _box(bound: float, shape: tuple[int, ...], low: float | None = None) -> spaces.Box:
    return spaces.Box(-bound if low is None else low, bound, shape, np.float64)


def _bounded(values, bound: float, low: float | None = None) -> np.ndarray:
    """A new float64 array of the few `values`: NaN as 0, the rest clipped to [low (-bound), bound] (plain floats:
    numpy's nan_to_num and clip cost more than the arithmetic on these 1-4 values)."""
    low = -bound if low is None else low
    items = values.tolist() if isinstance(values, np.ndarray) else values
    return np.array([min(max(v, low), bound) if v == v else 0.0 for v in items], dtype=np.float64)


def _estimate_observation(prediction) -> dict:
    """The observation's estimate entries of a HitPrediction (None, or not finite: zeros, flags 0)."""
    valid = (prediction is not None and bool(np.isfinite(prediction.point).all())
             and math.isfinite(prediction.time_to_hit))
    if not valid:
        return {"estimate": np.int64(0), "confident": np.int64(0), "hit_point": np.zeros(3),
                "hit_velocity": np.zeros(3), "time_to_hit": np.zeros(1), "hit_sigma": np.zeros(3)}
    velocity = prediction.velocity if prediction.velocity is not None else np.zeros(3)
    return {"estimate": np.int64(1), "confident": np.int64(bool(prediction.confident)),
            "hit_point": _bounded(prediction.point, POSITION_BOUND), "hit_velocity": _bounded(velocity, SPEED_BOUND),
            "time_to_hit": _bounded([prediction.time_to_hit], TIME_BOUND),
            "hit_sigma": _bounded(prediction.sigma, POSITION_BOUND, 0.0)}


def _config_of(config: ExperimentConfig | str | Path | None) -> ExperimentConfig:
    """An experiment config, or the one in a TOML file (None: the paper's)."""
    return config if isinstance(config, ExperimentConfig) else load_config(config)


class BattingEnv(gymnasium.Env):
    """One batting trial per episode, one 1 ms tick per step (module docstring: spaces, reward, termination).

    `config`: an ExperimentConfig or a TOML path (None: the paper's); `images`: the cameras' images in the
    observation; `rates`: actions carry desired joint rates too; `render_mode` "rgb_array": `render` returns
    PyBullet's TinyRenderer view of the scene."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / TICK)}

    def __init__(self, config: ExperimentConfig | str | Path | None = None, images: bool = False,
                 rates: bool = False, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError("render_mode", f"{render_mode!r} is not allowed; use None or 'rgb_array'")
        self.config, self.images, self.rates, self.render_mode = _config_of(config), images, rates, render_mode
        self._trial = Trial(self.config, sense_to_end=True)  # (the observations need the sensing to the end)
        self.action_space = self._action_space()
        self.observation_space = self._observation_space()
        self._last_tick: Tick | None = None
        self._over = True

    @property
    def trial(self) -> Trial:
        """The trial the episodes run (its planner, estimator, cameras and world, between steps)."""
        return self._trial

    def _action_space(self) -> spaces.Box:
        limits = self._trial.robot.limits
        q_min, q_max = np.asarray(limits.position_min, float), np.asarray(limits.position_max, float)
        if not self.rates:
            return spaces.Box(q_min, q_max, dtype=np.float64)
        v_max = np.asarray(limits.velocity_max, float)
        return spaces.Box(np.stack([q_min, -v_max]), np.stack([q_max, v_max]), dtype=np.float64)

    def _observation_space(self) -> spaces.Dict:
        entries = {"t": spaces.Box(0.0, MAX_TRIAL_TIME, (1,), np.float64), "q": _box(ANGLE_BOUND, (4,)),
                   "qd": _box(RATE_BOUND, (4,)), "measured": spaces.Discrete(2),
                   "ball_measured": _box(POSITION_BOUND, (3,)), "estimate": spaces.Discrete(2),
                   "confident": spaces.Discrete(2), "hit_point": _box(POSITION_BOUND, (3,)),
                   "hit_velocity": _box(SPEED_BOUND, (3,)), "time_to_hit": _box(TIME_BOUND, (1,)),
                   "hit_sigma": _box(POSITION_BOUND, (3,), 0.0)}
        if self.images:
            n = self.config.vision.image_size
            entries["images"] = spaces.Box(0, 255, (2, n, n), np.uint8)
        return spaces.Dict(entries)

    # ---- the episode ----------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a trial (module docstring): returns the observation at release and info {"seed", "throw"}."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"throw", "config"})
        if unknown:
            raise InputError("options", f"{', '.join(unknown)} not allowed; use throw and config")
        if "config" in options:
            self._use_config(options["config"])
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(MAX_SEED))
        throw = options.get("throw") or draw_throw(self.config, episode_seed)
        if not isinstance(throw, Throw):
            raise InputError("options.throw", f"needs a Throw, got {type(throw).__name__}")
        self._trial.reset(episode_seed, throw)
        self._last_tick, self._over = None, False
        return self._observation(), {"seed": episode_seed, "throw": throw}

    def _use_config(self, config: ExperimentConfig) -> None:
        """Run the next trials with `config`; its robot profile and image size must be this environment's (they
        shape its spaces)."""
        if not isinstance(config, ExperimentConfig):
            raise InputError("options.config", f"needs an ExperimentConfig, got {type(config).__name__}")
        if (config.robot_profile, config.vision.image_size) != (self.config.robot_profile,
                                                                 self.config.vision.image_size):
            raise InputError("options.config", "must keep the environment's robot_profile and vision.image_size "
                                               "(they shape its spaces): make another environment")
        if config != self.config:
            self._trial.close()
            self.config, self._trial = config, Trial(config, sense_to_end=True)

    def step(self, action):
        """One 1 ms tick toward the action's joint targets (None: the planner's); see the module docstring."""
        if self._over:
            raise gymnasium.error.ResetNeeded("the trial is over (or was never started): call reset()")
        try:
            tick = self._trial.step(self._targets(action))
        except TrialError as exc:
            return self._failed(exc)
        self._last_tick, self._over = tick, tick.done
        info = {"t": tick.t, "phase": tick.command.phase}
        if not tick.done:
            return self._observation(), 0.0, False, False, info
        result = tick.result
        info.update(outcome=result.outcome, row=result.row, result=result)
        reward = 1.0 if result.outcome is Outcome.BATTED else 0.0
        return self._observation(), reward, tick.decided, not tick.decided, info

    def _targets(self, action) -> np.ndarray | None:
        """The action as the trial's joint targets, clipped into the action space (None stays None)."""
        if action is None:
            return None
        targets = np.asarray(action, dtype=np.float64)
        if targets.shape != self.action_space.shape:
            raise InputError("action", f"needs shape {self.action_space.shape} (or None), got {targets.shape}")
        return np.clip(targets, self.action_space.low, self.action_space.high)

    def _failed(self, exc: TrialError):
        """The step of a trial whose physics failed: terminated, no reward, Outcome.ERROR with its error row."""
        from .executor import trial_error_row  # (the executor's error rows; it imports the log writers)

        trial, self._over = self._trial, True
        row = trial_error_row(self.config, trial.throw, trial.seed, exc)
        info = {"t": trial.k * TICK, "phase": trial.planner.phase, "outcome": Outcome.ERROR, "row": row, "error": exc}
        return self._observation(), 0.0, True, False, info

    def _observation(self) -> dict:
        """The observation of the trial's state now (module docstring)."""
        trial, tick = self._trial, self._last_tick
        world = trial.world
        measurement = tick.measurement if tick is not None else None
        observation = {"t": _bounded([trial.k * TICK], MAX_TRIAL_TIME, 0.0), "q": _bounded(world.q, ANGLE_BOUND),
                       "qd": _bounded(world.qd, RATE_BOUND), "measured": np.int64(measurement is not None),
                       "ball_measured": _bounded(np.zeros(3) if measurement is None else measurement.position,
                                                 POSITION_BOUND),
                       **_estimate_observation(tick.prediction if tick is not None else None)}
        if self.images:
            observation["images"] = np.stack(trial.vision.last_images())
        return observation

    def render(self) -> np.ndarray | None:
        """The scene now as an RGB image (height, width, 3) uint8, in render mode "rgb_array" (else None)."""
        if self.render_mode != "rgb_array":
            return None
        return self._trial.world.render()

    def close(self) -> None:
        """Close the trial's PyBullet world (again: nothing)."""
        self._trial.close()


def register() -> None:
    """Register ENV_ID with Gymnasium (once per process)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)


register()
