"""Goal-conditioned parking environment over a :class:`~park_env.scenario.Scenario`.

The observation, reward and success test follow highway-env's ``parking-v0`` (see
``ParkingEnv``'s docstring), so agents trained with SB3's HER run here unchanged; the
car, the obstacles and the collision test come from the project's own scenario,
kinematics and geometry modules, and the pose convention is the project's: the
rear-axle centre.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
import shapely
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from park_env.checks import (
    check_count,
    check_in_range,
    check_optional_count,
    check_positive,
    is_real,
    unknown_names,
)
from park_env.geometry import CollisionChecker
from park_env.goal import STRICT_PARKING, ParkingTolerance, heading_error
from park_env.kinematics import body_to_world, body_to_world_at, wrap_angle
from park_env.scenario import Scenario, ScenarioError
from park_env.scenario_io import load_scenario
from park_env.scenes import SCENES
from park_env.vehicle import Vehicle

SuccessTermination = Literal["is_success", "is_parked", "none"]
_TERMINATIONS = ("is_success", "is_parked", "none")
_TRACE_LENGTH = 10_000  # most recent rear-axle positions kept for drawing
_FEATURE_LIMIT = 1.0e6  # observation-space limit of the scaled x, y, vx, vy
# Ranges of ParkingEnvConfig's fields (documented in its docstring).
_SCALE_RANGE = (1.0e-3, 1.0e6)  # each observation scale
_POLICY_DT_RANGE = (0.01, 2.0)  # s: 100 Hz to 0.5 Hz
_MAX_SUBSTEPS = 100
_MAX_BEAMS = 1024
_RESET_OPTIONS = ("scenario",)  # the keys reset(options=...) reads
_STEER_BIAS_LIMIT = 0.2  # rad: largest |steer_bias_rad| (an 11 deg misalignment)
_LAG_RANGE = (0.0, 10.0)  # s: steer_lag_s and speed_lag_s
_WHEELBASE_SCALE_RANGE = (0.5, 2.0)
_STEER_RATE_RANGE = (0.0, 10.0)  # rad/s: default_steer_rate (0 excluded)
_MAX_WHEEL_ANGLE = 1.5  # rad: the wheels never turn further (tan stays finite)


@dataclass(frozen=True)
class ParkingEnvConfig:
    """Settings of a :class:`ParkingEnv` (all times in s, distances in m, angles in rad).

    The numbers are checked on construction: one outside its range (below) raises
    ``ValueError`` naming the field, the range and the value given.

    Attributes:
        policy_dt: time between two actions (s), in [0.01, 2] (100 Hz to 0.5 Hz);
            0.2 s is highway-env's 5 Hz.
        simulation_substeps: integration substeps per action, an int in [1, 100] (3 gives
            15 Hz); collisions are checked at the end of every substep.
        max_episode_steps: time limit in actions (truncation), an int >= 1; ``None`` for
            none.
        observation_scales: divisors of ``[x, y, vx, vy, cos_h, sin_h]`` (m, m, m/s, m/s,
            1, 1), each in [1e-3, 1e6] (smaller ones push the scaled features past the
            observation space's limits or float32's range).
        reward_weights: weights of the absolute scaled goal error in the reward.
        success_goal_reward: ``is_success`` when the goal reward exceeds ``-this``.
        collision_reward: added to the step reward on a crash.
        success_termination: which flag ends the episode: ``"is_success"`` (highway-env),
            ``"is_parked"`` (the strict test) or ``"none"`` (only crashes and the limit).
        range_sensor_beams: number of range beams, an int in [0, 1024] (0 = no
            ``"ranges"`` observation).
        range_sensor_max_range: beam range (m); ``None`` = 4 x the vehicle length.
        parked_position_tolerance: ``is_parked`` rear-axle distance to the goal (m).
        parked_heading_tolerance: ``is_parked`` heading error (rad).
        parked_speed_tolerance: ``is_parked`` largest speed (m/s).
        steer_rate_limited: move the steering angle towards the command at no more than
            ``vehicle.max_steer_rate`` instead of at once. A vehicle without a
            ``max_steer_rate`` (highway-env's car of the ``highway_lot`` scenes) gets
            ``default_steer_rate``: the env's ``scenario`` and ``vehicle`` then report
            the car with that limit, so a planner reading them plans for it.
        default_steer_rate: the steering-rate limit (rad/s) of ``steer_rate_limited`` for
            a vehicle that has none, in (0, 10]; 0.5 rad/s is the TPCAP car's (a road
            car's wheels take about 1.5 s from lock to centre). Unused otherwise.

    Model mismatch (the simulated car differs from ``scenario.vehicle``, which the
    planner, the expert and the observation's scales know; all off by default, and then
    the car moves exactly as without these fields):

    Attributes:
        steer_bias_rad: added to the steering actuator's angle (rad): the wheels turn
            ``steer + steer_bias_rad`` (a misaligned steering), in [-0.2, 0.2]; applied
            after the ``max_steer`` limit of the command.
        steer_lag_s: the steering actuator follows the commanded angle through a
            first-order lag of this time constant (s), in [0, 10]; 0: at once. With
            ``steer_rate_limited`` the lagged angle is also rate-limited.
        dynamics_wheelbase_scale: the simulated car's wheelbase is this times
            ``vehicle.wheelbase`` (curvature ``tan(wheel angle) / (scale * L)``), in
            [0.5, 2]; the body (collision footprint) is unchanged.
        speed_lag_s: the applied acceleration follows the commanded one through a
            first-order lag of this time constant (s), in [0, 10] (so the speed answers
            a step of commanded speed with that lag on top of the ramp); 0: at once.
            Each substep integrates the lag's mean acceleration over the substep.
    """

    policy_dt: float = 0.2
    simulation_substeps: int = 3
    max_episode_steps: int | None = 300
    observation_scales: tuple[float, ...] = (100.0, 100.0, 5.0, 5.0, 1.0, 1.0)
    reward_weights: tuple[float, ...] = (1.0, 0.3, 0.0, 0.0, 0.02, 0.02)
    success_goal_reward: float = 0.12
    collision_reward: float = -5.0
    success_termination: SuccessTermination = "is_success"
    range_sensor_beams: int = 0
    range_sensor_max_range: float | None = None
    parked_position_tolerance: float = STRICT_PARKING.position_m
    parked_heading_tolerance: float = STRICT_PARKING.heading_rad
    parked_speed_tolerance: float = STRICT_PARKING.speed
    steer_rate_limited: bool = False
    default_steer_rate: float = 0.5
    steer_bias_rad: float = 0.0
    steer_lag_s: float = 0.0
    dynamics_wheelbase_scale: float = 1.0
    speed_lag_s: float = 0.0

    @property
    def parking_tolerance(self) -> ParkingTolerance:
        """The ``is_parked`` tolerances as a :class:`~park_env.goal.ParkingTolerance`."""
        return ParkingTolerance(self.parked_position_tolerance, self.parked_heading_tolerance,
                                self.parked_speed_tolerance)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("observation_scales", "reward_weights"):
            set_(self, name, _float_tuple(getattr(self, name), name))
        low, high = _SCALE_RANGE
        for i, scale in enumerate(self.observation_scales):
            if not low <= scale <= high:
                raise ValueError(
                    f"observation_scales[{i}] must be in [{low:g}, {high:g}], got {scale!r} "
                    f"(observation_scales={self.observation_scales})"
                )
        if any(w < 0 for w in self.reward_weights):
            raise ValueError(f"reward_weights must be >= 0, got {self.reward_weights}")
        check_in_range(self, ("policy_dt",), *_POLICY_DT_RANGE, unit=" s")
        check_count(self, ("simulation_substeps",), minimum=1, maximum=_MAX_SUBSTEPS)
        check_optional_count(self, ("max_episode_steps",))
        check_count(self, ("range_sensor_beams",), minimum=0, maximum=_MAX_BEAMS)
        if self.range_sensor_max_range is not None:
            check_positive(self, ("range_sensor_max_range",))
        if self.success_termination not in _TERMINATIONS:
            raise ValueError(
                f"success_termination must be one of {_TERMINATIONS}, "
                f"got {self.success_termination!r}"
            )
        check_positive(self, ("success_goal_reward", "parked_position_tolerance",
                              "parked_heading_tolerance", "parked_speed_tolerance"))
        if not (is_real(self.collision_reward) and math.isfinite(self.collision_reward)):
            raise ValueError(f"collision_reward must be finite, got {self.collision_reward!r}")
        check_positive(self, ("default_steer_rate",))
        check_in_range(self, ("default_steer_rate",), *_STEER_RATE_RANGE, unit=" rad/s")
        check_in_range(self, ("steer_bias_rad",), -_STEER_BIAS_LIMIT, _STEER_BIAS_LIMIT,
                       unit=" rad")
        check_in_range(self, ("steer_lag_s", "speed_lag_s"), *_LAG_RANGE, unit=" s")
        check_in_range(self, ("dynamics_wheelbase_scale",), *_WHEELBASE_SCALE_RANGE)

    @property
    def model_mismatch(self) -> bool:
        """Whether any model-mismatch field is set (the simulated car is not the nominal one)."""
        return (self.steer_bias_rad != 0.0 or self.steer_lag_s > 0.0
                or self.dynamics_wheelbase_scale != 1.0 or self.speed_lag_s > 0.0)


def _float_tuple(values: Sequence[float], name: str) -> tuple[float, ...]:
    """``values`` as 6 floats; anything but a sequence of 6 finite reals raises ValueError."""
    items = list(values) if isinstance(values, Sequence | np.ndarray) \
        and not isinstance(values, str | bytes) else None
    if items is None or len(items) != 6 or not all(is_real(v) for v in items):
        raise ValueError(f"{name} must be 6 finite numbers, got {values!r}")
    out = tuple(float(v) for v in items)
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be 6 finite numbers, got {values!r}")
    return out


def _scenario_option(options: Any) -> Scenario | None:
    """The ``"scenario"`` of ``reset(options=...)`` (None if absent), after checking it."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(
            f"options must be a dict or None, got {type(options).__name__} {options!r}"
        )
    unknown = [key for key in options if key not in _RESET_OPTIONS]
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {', '.join(repr(k) for k in unknown)} in options; "
            f"known options: {', '.join(repr(k) for k in _RESET_OPTIONS)}"
        )
    scenario = options.get("scenario")
    if scenario is not None and not isinstance(scenario, Scenario):
        raise TypeError(
            f"options['scenario'] must be a Scenario (load a file with "
            f"park_env.scenario_io.load_scenario), got {type(scenario).__name__}"
        )
    return scenario


def _real_action(action: Any) -> np.ndarray:
    """``action`` as a float64 array if it holds only real numbers; TypeError naming it
    otherwise.

    Booleans are refused even inside a list of floats (numpy would turn them into 0 / 1),
    as are strings, bytes, complex numbers and other objects.
    """
    if isinstance(action, list | tuple) and any(
        isinstance(v, bool | np.bool_) for v in action
    ):
        raise TypeError(
            f"action must hold real numbers [acceleration, steering], got booleans in {action!r}"
        )
    values = np.asarray(action)
    kind = values.dtype.kind
    if kind not in "iuf":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes"}
        raise TypeError(
            f"action must hold real numbers [acceleration, steering], got "
            f"{what.get(kind, 'objects')} in {action!r}"
        )
    return values.astype(np.float64, copy=False)


def _distance_and_speed(v0: float, accel: float, vmax: float, dt: float) -> tuple[float, float]:
    """Signed distance (m) and final speed (m/s) after ``dt`` s of constant ``accel``.

    The speed ramps linearly from ``v0`` and saturates at ``+-vmax``; the distance is the
    exact integral of that speed profile.
    """
    v1 = v0 + accel * dt
    if -vmax <= v1 <= vmax:
        return 0.5 * (v0 + v1) * dt, v1
    limit = vmax if v1 > 0 else -vmax
    t_sat = (limit - v0) / accel  # accel != 0 here, and 0 <= t_sat < dt
    return v0 * t_sat + 0.5 * accel * t_sat * t_sat + limit * (dt - t_sat), limit


class ParkingEnv(gym.Env):
    """Park a kinematic car at a goal pose among the obstacles of a scenario.

    ## Description

    A goal-conditioned version of highway-env's ``parking-v0`` over any
    :class:`~park_env.scenario.Scenario`: the paper's reverse and parallel parking
    scenes, realistic bays and parallel slots, a replica of highway-env's lot, or a
    scenario file. The car is the scenario's vehicle, driven by the rear-axle
    single-track model with bounded steering; every substep is integrated exactly
    (a constant-curvature arc: the closed form of :func:`park_env.kinematics.arc_step`,
    in scalar math for speed, with the exact distance of the speed ramp). Collisions are
    those of :class:`park_env.geometry.CollisionChecker`: the whole body
    (``"footprint"``) or the rear-axle centre (``"point"``) must avoid the obstacles
    and stay inside the bounds.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: ``[acceleration, steering]``, scaled to
    ``a * vehicle.max_acceleration`` (m/s^2) and ``s * vehicle.max_steer`` (rad; positive
    turns left). Finite values outside [-1, 1] are clipped; NaN or inf raises
    ``ValueError``, and so does any shape but (2,); strings, booleans, complex numbers
    and other objects raise ``TypeError`` (any int or float dtype, or a list of Python
    / numpy reals, is accepted). The speed is clipped to ``+-vehicle.max_speed`` (m/s). The steering
    angle is applied at once (as in highway-env) unless ``steer_rate_limited``.

    ## Observation Space

    ``Dict`` with ``observation``, ``achieved_goal`` and ``desired_goal``, each
    a ``Box`` of shape (6,), float32, holding highway-env's features
    ``[x, y, vx, vy, cos_h, sin_h]`` of the rear-axle centre divided by
    ``observation_scales`` (default ``(100, 100, 5, 5, 1, 1)``: metres, m/s, unitless).
    ``observation`` equals ``achieved_goal``; ``desired_goal`` is the goal pose at rest.
    The space's limits are +-1e6 on the scaled x, y, vx, vy (finite only to satisfy
    Gymnasium's checker; highway-env uses +-inf) and +-1 / scale on cos_h and sin_h.
    With ``range_sensor_beams = n > 0`` a key ``ranges``, ``Box(0, 1, (n,), float32)``,
    holds the free distance from the car body to the nearest obstacle or bound along
    ``n`` evenly spaced beams (beam 0 straight ahead, counter-clockwise), divided by
    the beam range and clipped to [0, 1]. Beams start at the body's centre and the
    body's outline is subtracted (for the point model: the rear-axle centre, nothing
    subtracted). Obstacles are in no other key, as in highway-env.

    ## Rewards

    ``compute_reward(achieved_goal, desired_goal, info) =
    -(|achieved_goal - desired_goal| . reward_weights) ** 0.5`` (highway-env's formula,
    batched over leading axes for HER), plus ``collision_reward`` (-5) on the step that
    crashes.

    ## Starting State

    The scenario's start pose at rest with the wheels straight. With ``scene`` and
    ``randomize=True`` every reset draws a new scenario from
    ``SCENES[scene].make(self.np_random)``; otherwise the scene's default instance
    (or the given ``scenario``) is used each time. ``reset(options={"scenario": s})``
    runs one episode on ``s``. The same seed gives the same episode. ``options`` must be a
    dict or None (else ``TypeError``) whose only key is ``"scenario"`` (else
    ``ValueError`` listing it); a refused reset changes nothing.

    ## Episode End

    Terminated on a collision (the car stops at the first colliding substep) or, with
    the default ``success_termination="is_success"``, when highway-env's loose success
    test passes (goal reward above ``-success_goal_reward``; 1.44 m of x error alone,
    any speed). Truncated after ``max_episode_steps`` actions (default 300, i.e. 60 s at
    5 Hz; highway-env allows 500 steps, 100 s; the scripted bay manoeuvre of
    ``python -m park_env.demo`` takes 86 steps). The registered ids
    apply the limit with Gymnasium's ``TimeLimit`` instead (the env's own limit is off
    there), so ``gymnasium.make(id, max_episode_steps=n)`` changes it.

    Gymnasium leaves ``step()`` after the end undefined; here ``step()`` after
    ``terminated=True`` raises ``gymnasium.error.ResetNeeded`` (naming the reason:
    ``crashed``, ``is_success`` or ``is_parked``) and changes nothing: the car stays
    where the episode ended and ``pose``, ``speed`` and the last observation stay valid
    until ``reset()``. After truncation alone the car may drive on, as with Gymnasium's
    ``TimeLimit`` (``truncated`` stays True); start a new episode with ``reset()``.

    ``info`` holds ``is_success`` (highway-env's test), ``is_parked`` (strict: within
    0.1 m and 3 deg of the goal, speed below 0.05 m/s), ``crashed``, ``clearance``
    (m, as :meth:`CollisionChecker.clearance`; 0 in collision, inf with nothing to hit),
    ``position_error_m``, ``heading_error_rad`` (absolute, wrapped), ``speed`` (m/s)
    and ``steer`` (rad).

    ## Arguments

    ``scene`` (a name of :data:`park_env.scenes.SCENES`) or ``scenario`` (a
    :class:`Scenario` or a JSON / TPCAP CSV path), ``randomize``, ``render_mode``
    (``"human"`` or ``"rgb_array"``), ``render_size`` (width, height in pixels) and
    every field of :class:`ParkingEnvConfig` as a keyword.

    For tools such as the planner-based expert the unwrapped env exposes
    ``scenario``, ``pose`` (``[x, y, heading]``), ``speed``, ``steer``, ``checker``,
    ``vehicle``, ``config`` and ``set_path_overlay(xy)`` (drawn on top of renders).

    ## Version History

    * v0: initial version (highway-env 1.12 ``parking-v0`` observation and reward).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        *,
        scene: str | None = None,
        scenario: Scenario | str | Path | None = None,
        randomize: bool = True,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (640, 480),
        **config: Any,
    ) -> None:
        super().__init__()
        unknown = unknown_names(config, self.keywords(), "ParkingEnv keyword")
        if unknown:
            raise TypeError(unknown)
        self.config = ParkingEnvConfig(**config)
        self._parking_tolerance = self.config.parking_tolerance
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        if (scene is None) == (scenario is None):
            raise ValueError("ParkingEnv needs exactly one of scene= (a SCENES name) or scenario=")
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.config.policy_dt))}
        self.scene = scene
        self.randomize = bool(randomize) and scene is not None
        if scene is not None:
            unknown = unknown_names([scene], SCENES, "scene")
            if unknown:
                raise ValueError(unknown)
            self._make_scene = SCENES[scene].make
            self._fixed_scenario: Scenario | None = None
            self._default_instance = default = self._make_scene(None)
        else:
            if not isinstance(scenario, Scenario):
                scenario = load_scenario(scenario)
            self._fixed_scenario = scenario
            default = scenario

        self._dt = self.config.policy_dt / self.config.simulation_substeps
        self._inv_scales = tuple(1.0 / s for s in self.config.observation_scales)
        self._weights = np.array(self.config.reward_weights)
        self._weights.flags.writeable = False

        # Finite but loose limits on x, y, vx, vy (Gymnasium's checker flags infinite ones);
        # cos and sin are bounded by 1 / scale.
        trig = [1.0 / s for s in self.config.observation_scales[4:]]
        limit = np.array([_FEATURE_LIMIT] * 4 + trig, dtype=np.float32)
        feature = spaces.Box(-limit, limit, shape=(6,), dtype=np.float32)
        keys: dict[str, spaces.Space] = {
            "observation": feature,
            "achieved_goal": feature,
            "desired_goal": feature,
        }
        n_beams = self.config.range_sensor_beams
        if n_beams > 0:
            keys["ranges"] = spaces.Box(0.0, 1.0, shape=(n_beams,), dtype=np.float32)
        self.observation_space = spaces.Dict(keys)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

        self._renderer = None
        self._window = None
        self._path_overlay: np.ndarray | None = None
        self._trace: deque[tuple[float, float]] = deque(maxlen=_TRACE_LENGTH)
        # the last scenario installed, as given and as run, with its checker
        self._installed: tuple[Scenario, Scenario, CollisionChecker] | None = None
        self._set_scenario(default)

    @classmethod
    def keywords(cls) -> tuple[str, ...]:
        """Every keyword the constructor takes (``gym.make`` passes its own on): ``scene``,
        ``scenario``, ``randomize``, ``render_mode``, ``render_size`` and the fields of
        :class:`ParkingEnvConfig`. Any other raises ``TypeError`` naming it."""
        own = [p.name for p in inspect.signature(cls.__init__).parameters.values()
               if p.kind is inspect.Parameter.KEYWORD_ONLY]
        return (*own, *(f.name for f in fields(ParkingEnvConfig)))

    # ------------------------------------------------------------------ public state
    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode."""
        return self._scenario

    @property
    def checker(self) -> CollisionChecker:
        """The collision checker of the current scenario."""
        return self._checker

    @property
    def vehicle(self) -> Vehicle:
        """The current scenario's vehicle."""
        return self._scenario.vehicle

    @property
    def pose(self) -> np.ndarray:
        """Rear-axle pose ``[x, y, heading]`` (m, m, rad; heading in [-pi, pi))."""
        return np.array([self._x, self._y, self._h])

    @property
    def speed(self) -> float:
        """Signed speed of the rear-axle centre (m/s; negative when reversing)."""
        return self._v

    @property
    def steer(self) -> float:
        """Steering actuator's angle (rad): the front-wheel angle, less the config's
        ``steer_bias_rad`` (0 by default)."""
        return self._steer

    @property
    def elapsed_steps(self) -> int:
        """Actions taken in this episode."""
        return self._steps

    @property
    def trace(self) -> np.ndarray:
        """Rear-axle positions (N, 2) visited this episode, one per action (m)."""
        return np.array(self._trace, dtype=float).reshape(-1, 2)

    def set_path_overlay(self, xy: np.ndarray | None) -> None:
        """Draw a path (N, >=2 array of x, y in m; extra columns ignored) on top of renders."""
        if xy is None:
            self._path_overlay = None
            return
        xy = np.asarray(xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] < 2:
            raise ValueError(f"path overlay must have shape (N, 2) or (N, 3), got {xy.shape}")
        if not np.all(np.isfinite(xy[:, :2])):
            raise ValueError("path overlay contains NaN or inf")
        self._path_overlay = xy[:, :2].copy()

    # ------------------------------------------------------------------ scenario setup
    def _rate_limited_scenario(self, scenario: Scenario) -> Scenario:
        """``scenario`` as the env runs it: with ``steer_rate_limited``, a vehicle without
        a ``max_steer_rate`` gets the config's ``default_steer_rate``."""
        if not self.config.steer_rate_limited or scenario.vehicle.max_steer_rate is not None:
            return scenario
        return scenario.with_(vehicle=replace(
            scenario.vehicle, max_steer_rate=self.config.default_steer_rate))

    def _set_scenario(self, scenario: Scenario) -> None:
        """Install a scenario: checker, precomputed geometry, and the car at its start."""
        if not isinstance(scenario, Scenario):
            raise TypeError(f"expected a Scenario, got {type(scenario).__name__}")
        if self._installed is not None and self._installed[0] is scenario:
            _, scenario, checker = self._installed
        else:
            given, scenario = scenario, self._rate_limited_scenario(scenario)
            checker = CollisionChecker(scenario)
            self._installed = (given, scenario, checker)
        self._scenario = scenario
        self._checker = checker
        vehicle = scenario.vehicle
        self._point_model = scenario.collision_model == "point"
        self._has_obstacles = not checker.obstacles.is_empty
        self._body = vehicle.body_corners()
        self._body_list = [tuple(c) for c in self._body.tolist()]
        self._bounds = scenario.bounds

        gx, gy, gh = scenario.goal
        s = self._inv_scales
        self._goal = (float(gx), float(gy), float(gh))
        self._goal_obs = np.array(
            [gx * s[0], gy * s[1], 0.0, 0.0, math.cos(gh) * s[4], math.sin(gh) * s[5]],
            dtype=np.float32,
        )
        for label, pose in (("goal", scenario.goal), ("start", scenario.start)):
            if self._collisions(np.array([pose], dtype=float))[0]:
                raise ScenarioError(
                    label, f"pose {list(pose)} of scenario {scenario.name!r} is in collision "
                    f"({scenario.collision_model} model)"
                )
        if self.config.range_sensor_beams > 0:
            self._setup_ranges()
        if self._renderer is not None and self._renderer.scenario is not scenario:
            self._renderer = None
        self._x, self._y = float(scenario.start[0]), float(scenario.start[1])
        self._h = wrap_angle(float(scenario.start[2]))
        self._v = 0.0
        self._steer = 0.0
        self._accel = 0.0  # applied acceleration (m/s^2); lags the command with speed_lag_s
        self._steps = 0
        self._crashed = False
        self._ended: str | None = None  # why the episode terminated; None while it runs
        self._trace.clear()
        self._trace.append((self._x, self._y))

    def _setup_ranges(self) -> None:
        """Precompute the obstacle edges and the beam geometry of the range sensor."""
        vehicle = self._scenario.vehicle
        edges = []
        for poly in self._scenario.obstacles:
            ring = np.asarray(poly, dtype=float)
            edges.append(np.hstack([ring, np.roll(ring, -1, axis=0)]))
        if self._bounds is not None:
            x0, y0, x1, y1 = self._bounds
            ring = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            edges.append(np.hstack([ring, np.roll(ring, -1, axis=0)]))
        seg = np.vstack(edges) if edges else np.zeros((0, 4))
        self._seg_a = seg[:, :2]
        self._seg_d = seg[:, 2:] - seg[:, :2]
        n = self.config.range_sensor_beams
        angles = 2 * np.pi * np.arange(n) / n
        self._beam_cos, self._beam_sin = np.cos(angles), np.sin(angles)
        if self._point_model:
            self._beam_origin = 0.0
            self._beam_offset = np.zeros(n)
        else:
            half_len, half_w = vehicle.length / 2, vehicle.width / 2
            self._beam_origin = vehicle.centre_offset
            with np.errstate(divide="ignore"):
                self._beam_offset = np.minimum(
                    half_len / np.abs(self._beam_cos), half_w / np.abs(self._beam_sin)
                )
        max_range = self.config.range_sensor_max_range
        self._max_range = float(max_range) if max_range is not None else 4.0 * vehicle.length

    # ------------------------------------------------------------------ geometry
    def _corners(self, poses: np.ndarray) -> np.ndarray:
        """Body corners (N, 4, 2) of poses (N, 3)."""
        return body_to_world(poses, self._body)

    def _collisions(self, poses: np.ndarray) -> np.ndarray:
        """Per pose (N, 3): in collision (same answer as ``CollisionChecker.collides``)."""
        checker = self._checker
        if self._point_model:
            xy = poses[:, :2]
            hit = (
                shapely.intersects_xy(checker.obstacles, xy[:, 0], xy[:, 1])
                if self._has_obstacles else np.zeros(len(poses), dtype=bool)
            )
        else:
            corners = self._corners(poses)
            self._last_corners = corners[-1].tolist()
            self._last_shapes = shapely.polygons(corners)
            hit = (
                shapely.intersects(checker.obstacles, self._last_shapes)
                if self._has_obstacles else np.zeros(len(poses), dtype=bool)
            )
            xy = corners
        if self._bounds is not None:
            x0, y0, x1, y1 = self._bounds
            x, y = xy[..., 0], xy[..., 1]
            inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            hit = hit | ~(inside.all(axis=-1) if inside.ndim > 1 else inside)
        return np.asarray(hit, dtype=bool)

    def _first_collision(self, poses: list[tuple[float, float, float]]) -> int | None:
        """Index of the first pose in collision (as ``CollisionChecker.collides``), or None.

        Also leaves the last pose's body corners and polygon for :meth:`_clearance`.
        """
        bounds = self._bounds
        if self._point_model:
            first = None
            if bounds is not None:
                x0, y0, x1, y1 = bounds
                for k, (x, y, _) in enumerate(poses):
                    if not (x0 <= x <= x1 and y0 <= y <= y1):
                        first = k
                        break
            if self._has_obstacles:
                xs = [p[0] for p in poses]
                ys = [p[1] for p in poses]
                hits = shapely.intersects_xy(self._checker.obstacles, xs, ys)
                if hits.any():
                    k = int(np.argmax(hits))
                    first = k if first is None else min(first, k)
            return first
        corner_lists = [body_to_world_at(x, y, h, self._body_list) for x, y, h in poses]
        self._last_corners = corner_lists[-1]
        first = None
        if bounds is not None:
            x0, y0, x1, y1 = bounds
            for k, corners in enumerate(corner_lists):
                if not all(x0 <= cx <= x1 and y0 <= cy <= y1 for cx, cy in corners):
                    first = k
                    break
        self._last_shapes = shapely.polygons(np.array(corner_lists))
        if self._has_obstacles:
            hits = shapely.intersects(self._checker.obstacles, self._last_shapes)
            if hits.any():
                k = int(np.argmax(hits))
                first = k if first is None else min(first, k)
        return first

    def _clearance(self) -> float:
        """Clearance (m) of the current pose; call right after ``_collisions`` on it."""
        if self._crashed:
            return 0.0
        distance = math.inf
        if self._point_model:
            if self._has_obstacles:
                point = shapely.Point(self._x, self._y)
                distance = float(shapely.distance(self._checker.obstacles, point))
            xs, ys = (self._x,), (self._y,)
        else:
            if self._has_obstacles:
                distance = float(shapely.distance(self._checker.obstacles, self._last_shapes[-1]))
            xs = [cx for cx, _ in self._last_corners]
            ys = [cy for _, cy in self._last_corners]
        if self._bounds is not None:
            x0, y0, x1, y1 = self._bounds
            inner = min(min(xs) - x0, x1 - max(xs), min(ys) - y0, y1 - max(ys))
            distance = min(distance, float(inner))
        return max(distance, 0.0)

    def _ranges(self) -> np.ndarray:
        """The range-sensor reading (beams,), scaled to [0, 1]."""
        ch, sh = math.cos(self._h), math.sin(self._h)
        ox = self._x + self._beam_origin * ch
        oy = self._y + self._beam_origin * sh
        ux = ch * self._beam_cos - sh * self._beam_sin  # beam directions in the world (B,)
        uy = sh * self._beam_cos + ch * self._beam_sin
        if len(self._seg_a) == 0:
            return np.ones(len(ux), dtype=np.float32)
        ax = self._seg_a[:, 0] - ox  # (M,)
        ay = self._seg_a[:, 1] - oy
        dx, dy = self._seg_d[:, 0], self._seg_d[:, 1]
        denom = ux[:, None] * dy[None, :] - uy[:, None] * dx[None, :]  # (B, M)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax[None, :] * dy[None, :] - ay[None, :] * dx[None, :]) / denom
            u = (ax[None, :] * uy[:, None] - ay[None, :] * ux[:, None]) / denom
        valid = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
        hit = np.where(valid, t, np.inf).min(axis=1)
        free = (hit - self._beam_offset) / self._max_range
        return np.clip(free, 0.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode; ``options={"scenario": Scenario}`` overrides the scenario once.

        Raises:
            TypeError: ``options`` is neither a dict (a mapping) nor None, or
                ``options["scenario"]`` is not a :class:`Scenario`.
            ValueError: ``options`` has a key other than ``"scenario"``.
        """
        # Checked before anything changes: a refused reset leaves the env as it was.
        scenario = _scenario_option(options)
        super().reset(seed=seed)
        if scenario is None:
            if self._fixed_scenario is not None:
                scenario = self._fixed_scenario
            elif self.randomize:
                scenario = self._make_scene(self.np_random)
            else:
                scenario = self._default_instance
        self._set_scenario(scenario)
        poses = np.array([[self._x, self._y, self._h]])
        self._crashed = bool(self._collisions(poses)[0])
        obs = self._observation()
        info = self._info(obs)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply ``[acceleration, steering]`` in [-1, 1] for ``policy_dt`` seconds.

        Raises:
            gymnasium.error.ResetNeeded: the episode has terminated (see "Episode End").
            TypeError: the action holds anything but real numbers (strings, booleans,
                complex numbers, objects).
            ValueError: the action's shape is not (2,), or it holds NaN or inf.
        """
        if self._ended is not None:
            raise ResetNeeded(
                f"step() called after the episode terminated ({self._ended}, at step "
                f"{self._steps}); call reset() first (the car stays where it ended)"
            )
        act = _real_action(action)
        if act.shape != (2,):
            raise ValueError(
                f"action must have shape (2,) [acceleration, steering], got {act.shape}"
            )
        a_cmd, s_cmd = float(act[0]), float(act[1])
        if not (math.isfinite(a_cmd) and math.isfinite(s_cmd)):
            raise ValueError(f"action must be finite, got {act.tolist()} (NaN or inf)")
        vehicle = self._scenario.vehicle
        accel = min(1.0, max(-1.0, a_cmd)) * vehicle.max_acceleration
        steer_cmd = min(1.0, max(-1.0, s_cmd)) * vehicle.max_steer
        vmax, dt, wheelbase = vehicle.max_speed, self._dt, vehicle.wheelbase
        rate_limited = self.config.steer_rate_limited and vehicle.max_steer_rate is not None
        max_change = vehicle.max_steer_rate * dt if rate_limited else 0.0

        # Integrate every substep exactly (scalar math: numpy costs more on 3 numbers).
        x, y, h, v, steer = self._x, self._y, self._h, self._v, self._steer
        poses: list[tuple[float, float, float]] = []
        speeds: list[float] = []
        if self.config.model_mismatch:
            steer = self._mismatched_substeps(poses, speeds, accel, steer_cmd, max_change)
        else:
            for _ in range(self.config.simulation_substeps):
                if rate_limited:
                    new_steer = steer + min(max_change, max(-max_change, steer_cmd - steer))
                    kappa = math.tan(0.5 * (steer + new_steer)) / wheelbase
                    steer = new_steer
                else:
                    steer = steer_cmd
                    kappa = math.tan(steer) / wheelbase
                ds, v = _distance_and_speed(v, accel, vmax, dt)
                x, y, h = _arc(x, y, h, ds, kappa)
                poses.append((x, y, h))
                speeds.append(v)

        last = self._first_collision(poses)
        if last is None:
            last = len(poses) - 1
        else:
            self._crashed = True  # the car stops at the first colliding substep
        self._x, self._y, h = poses[last]
        self._h = wrap_angle(h)
        self._v = 0.0 if self._crashed else speeds[last]
        if self._crashed:
            self._accel = 0.0
        self._steer = steer
        self._steps += 1
        self._trace.append((self._x, self._y))

        obs = self._observation()
        info = self._info(obs)
        reward = self._goal_reward
        if self._crashed:
            reward += self.config.collision_reward
        term = self.config.success_termination
        terminated = self._crashed or (term != "none" and bool(info[term]))
        if terminated:
            self._ended = "crashed" if self._crashed else term
        limit = self.config.max_episode_steps
        truncated = limit is not None and self._steps >= limit and not terminated
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _mismatched_substeps(self, poses: list[tuple[float, float, float]],
                             speeds: list[float], accel_cmd: float, steer_cmd: float,
                             max_change: float) -> float:
        """The substeps of one action with the model-mismatch fields of the config
        (see :class:`ParkingEnvConfig`): appends each substep's pose and speed, updates
        the applied acceleration and returns the actuator's steering angle at the end.

        Each substep's curvature is that of the mean wheel angle over the substep
        (``steer + steer_bias_rad``, the actuator's angle lagged and rate-limited), and
        its acceleration the mean of the lagged acceleration; both integrated exactly.
        """
        cfg = self.config
        vehicle = self._scenario.vehicle
        dt = self._dt
        wheelbase = cfg.dynamics_wheelbase_scale * vehicle.wheelbase
        rate_limited = cfg.steer_rate_limited and vehicle.max_steer_rate is not None
        steer_decay = math.exp(-dt / cfg.steer_lag_s) if cfg.steer_lag_s > 0.0 else 0.0
        if cfg.speed_lag_s > 0.0:
            accel_decay = math.exp(-dt / cfg.speed_lag_s)
            accel_mean_share = cfg.speed_lag_s / dt * (1.0 - accel_decay)
        else:
            accel_decay, accel_mean_share = 0.0, 0.0
        bias = cfg.steer_bias_rad
        x, y, h, v, steer, accel = self._x, self._y, self._h, self._v, self._steer, self._accel
        for _ in range(cfg.simulation_substeps):
            target = steer_cmd + (steer - steer_cmd) * steer_decay  # the lag, exactly
            if rate_limited:
                target = steer + min(max_change, max(-max_change, target - steer))
            wheel = 0.5 * (steer + target) + bias
            wheel = min(_MAX_WHEEL_ANGLE, max(-_MAX_WHEEL_ANGLE, wheel))
            kappa = math.tan(wheel) / wheelbase
            steer = target
            mean_accel = accel_cmd + (accel - accel_cmd) * accel_mean_share
            accel = accel_cmd + (accel - accel_cmd) * accel_decay
            ds, v = _distance_and_speed(v, mean_accel, vehicle.max_speed, dt)
            x, y, h = _arc(x, y, h, ds, kappa)
            poses.append((x, y, h))
            speeds.append(v)
        self._accel = accel
        return steer

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any, p: float = 0.5
    ) -> np.ndarray | float:
        """highway-env's goal reward ``-(|achieved - desired| . weights) ** p``.

        Works on single goals (6,) (returns a float) and on batches (N, 6) (returns (N,)),
        as HER needs; ``info`` is ignored.
        """
        error = np.abs(np.asarray(achieved_goal) - np.asarray(desired_goal))
        return -np.power(np.dot(error, self._weights), p)

    def _observation(self) -> dict[str, np.ndarray]:
        s = self._inv_scales
        ch, sh = math.cos(self._h), math.sin(self._h)
        achieved = np.array(
            [self._x * s[0], self._y * s[1], self._v * ch * s[2], self._v * sh * s[3],
             ch * s[4], sh * s[5]],
            dtype=np.float32,
        )
        obs = {
            "observation": achieved,
            "achieved_goal": achieved.copy(),
            "desired_goal": self._goal_obs.copy(),
        }
        if self.config.range_sensor_beams > 0:
            obs["ranges"] = self._ranges()
        return obs

    def _info(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        gx, gy, gh = self._goal
        position_error = math.hypot(self._x - gx, self._y - gy)
        heading_err = heading_error(self._h, gh)
        goal_reward = self._goal_reward = float(
            self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None)
        )
        cfg = self.config
        return {
            "is_success": goal_reward > -cfg.success_goal_reward,
            "is_parked": self._parking_tolerance.admits(position_error, heading_err, self._v),
            "crashed": self._crashed,
            "clearance": self._clearance(),
            "position_error_m": position_error,
            "heading_error_rad": heading_err,
            "speed": self._v,
            "steer": self._steer,
        }

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: draw in a window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to the env")
            return None
        from park_env.envs.rendering import HumanWindow, ScenarioRenderer  # pygame: on render

        if self._renderer is None:
            self._renderer = ScenarioRenderer(self._scenario, size=self.render_size)
        surface = self._renderer.draw(
            poses=self.pose[None, :], path=self._path_overlay, trace=self.trace
        )
        if self.render_mode == "rgb_array":
            return self._renderer.to_array(surface)
        if self._window is None:
            self._window = HumanWindow(self.render_size, title=f"park_env: {self._scenario.name}")
        self._window.show(surface, fps=self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Close the window (if any); safe to call more than once."""
        if self._window is not None:
            self._window.close()
            self._window = None
        self._renderer = None


def _arc(x: float, y: float, h: float, ds: float, kappa: float) -> tuple[float, float, float]:
    """Exact pose after an arc of signed length ``ds`` (m) and curvature ``kappa`` (1/m).

    The closed form of :func:`park_env.kinematics.arc_step` on one pose, in scalar math
    (the tests check that both agree).
    """
    dth = ds * kappa
    half = 0.5 * dth
    chord = ds * (math.sin(half) / half) if half != 0.0 else ds
    mid = h + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), h + dth

