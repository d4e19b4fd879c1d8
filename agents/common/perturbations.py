"""A noisy world: perturbations of the parking envs, as Gymnasium wrappers and env config.

:class:`Perturbations` (every field off by default) says what to perturb;
:func:`make_perturbed_env` makes an env with them (``agents.evaluate`` and
``agents.collect`` take them as flags, see :func:`add_perturbation_flags`):

* ``action_noise`` (σ, in the normalised action's units): :class:`ActionNoise` adds
  Gaussian noise to each ``[acceleration, steering]`` action in [-1, 1] and clips the sum
  to the action space. σ = 0.1 is 10 % of the largest acceleration and steering angle.
* ``obs_noise`` (σ, in the observation's own *scaled* units): :class:`ObservationNoise`
  adds Gaussian noise to the ``"observation"`` vector (and the same draw to
  ``"achieved_goal"``, which is the same measured state); ``"desired_goal"`` and
  ``"ranges"`` are untouched. With the default scales ``(100, 100, 5, 5, 1, 1)`` of both
  park_env and highway-env, σ = 0.01 is 1 m in x and y, 0.05 m/s in vx and vy and 0.01 in
  cos h and sin h.
* ``obs_delay`` (steps): :class:`ObservationDelay` hands the policy the observation of
  ``k`` steps ago (the reset's observation until there is one). ``info`` is not delayed.
* ``steer_bias_rad`` (rad, added to the applied steering) and ``steer_lag_s`` (first-order
  steering lag, s);
* model mismatch: ``wheelbase_error`` (fraction: the simulated car's wheelbase is
  ``(1 + e)`` times the nominal one) and ``speed_lag_s`` (first-order lag of the applied
  acceleration behind the command, s).

Where each perturbation acts:

* park_env (``ParkEnv/...`` ids): the last four are :class:`~park_env.envs.parking.ParkingEnvConfig`
  fields (``steer_bias_rad``, ``steer_lag_s``, ``dynamics_wheelbase_scale``,
  ``speed_lag_s``) added to the env's config (:func:`perturbed_config`), simulated
  inside every substep.
* highway-env: its public API is the action, so the steering bias and the two lags are
  action wrappers (:class:`ActuatorLag`, at the policy step: each step holds the mean of
  the continuous first-order response over the step; the bias is a shift of the
  normalised steering, so highway-env's clip to [-1, 1] cuts it off at full lock). A
  wheelbase error is refused (:class:`PerturbationError`): highway-env's kinematics take
  the wheelbase from the body's ``LENGTH``, which is also its collision box.

Seeding: every random wrapper draws from its own generator, re-seeded by each
``reset(seed=s)`` from ``(s, its own salt)``; the same seed gives the same noise, and
the action noise is independent of the observation noise. ``reset()`` without a seed
continues the stream (the first one, never seeded, starts from seed 0: wall time never
decides a draw).

The expert (:class:`~agents.expert.policy.ExpertPolicy`) reads the car's true state from
the simulator, so observation noise and delay change what learned policies see, not
what the expert does; action noise, steering and model mismatch act on every policy.
"""

from __future__ import annotations

import argparse
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.common.observations import Observation, is_park_env
from park_env.checks import check_count, check_in_range, check_non_negative, unknown_names

#: Salts of the random wrappers' generators (so that their draws are independent).
ACTION_NOISE_SALT = 0xAC7
OBSERVATION_NOISE_SALT = 0x0B5
#: The highway-env action's channels: [acceleration, steering].
ACCELERATION, STEERING = 0, 1


class PerturbationError(ValueError):
    """A perturbation the env cannot simulate, or one given twice (the message says which)."""


@dataclass(frozen=True)
class Perturbations:
    """What to perturb (all off by default; see the module doc for units and where each acts)."""

    action_noise: float = 0.0
    """σ of the Gaussian noise on the normalised action (>= 0, at most 1)."""
    obs_noise: float = 0.0
    """σ of the Gaussian noise on the observation vector, in the env's scaled observation
    units (>= 0, at most 1)."""
    obs_delay: int = 0
    """Steps by which observations reach the policy late (int in [0, 50])."""
    steer_bias_rad: float = 0.0
    """Added to the applied steering angle (rad, |bias| <= 0.2)."""
    steer_lag_s: float = 0.0
    """Time constant of the first-order steering lag (s, in [0, 10])."""
    wheelbase_error: float = 0.0
    """The simulated wheelbase is ``(1 + e) * L`` (in [-0.5, 1])."""
    speed_lag_s: float = 0.0
    """Time constant of the first-order lag of the applied acceleration (s, in [0, 10])."""

    def __post_init__(self) -> None:
        check_in_range(self, ("action_noise", "obs_noise"), 0.0, 1.0)
        check_count(self, ("obs_delay",), minimum=0, maximum=50)
        check_in_range(self, ("steer_bias_rad",), -0.2, 0.2, unit=" rad")
        check_in_range(self, ("steer_lag_s", "speed_lag_s"), 0.0, 10.0, unit=" s")
        check_in_range(self, ("wheelbase_error",), -0.5, 1.0)
        check_non_negative(self, ("action_noise", "obs_noise"))

    @property
    def active(self) -> bool:
        """Whether anything is perturbed."""
        return self != Perturbations()

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-able dict (all of them, defaults included)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> Perturbations:
        """From a dict of fields (``None`` or ``{}``: nothing perturbed).

        Raises:
            PerturbationError: a key that is not a field.
        """
        data = dict(data or {})
        problem = unknown_names(data, (f.name for f in fields(cls)), "perturbation")
        if problem:
            raise PerturbationError(problem)
        return cls(**data)


class _NoiseStream:
    """Gaussian draws of σ ``sigma`` from a generator seeded by ``(seed, salt)``.

    Never reseeded, the stream starts from seed 0; :meth:`reseed` with ``None`` continues
    it (see "Seeding" in the module doc).
    """

    def __init__(self, sigma: float, salt: int, what: str) -> None:
        if not (math.isfinite(sigma) and sigma >= 0):
            raise PerturbationError(f"{what} σ must be a finite number >= 0, got {sigma!r}")
        self.sigma = float(sigma)
        self._salt = salt
        self._rng = np.random.default_rng([0, salt])

    def reseed(self, seed: int | None) -> None:
        """Start the stream again from ``(seed, salt)``; ``None`` leaves it as it is."""
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), self._salt])

    def draw(self, shape: tuple[int, ...]) -> np.ndarray:
        """The next draw, of shape ``shape``."""
        return self._rng.normal(0.0, self.sigma, size=shape)


class ActionNoise(gym.ActionWrapper):
    """Gaussian noise of σ ``sigma`` on every entry of a Box action, clipped to the space.

    Seeded by ``reset(seed=...)`` (see the module doc).
    """

    def __init__(self, env: gym.Env, sigma: float) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, spaces.Box):
            raise PerturbationError(
                f"action noise needs a Box action space, got {env.action_space}")
        self._noise = _NoiseStream(sigma, ACTION_NOISE_SALT, "action noise")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        self._noise.reseed(seed)
        return self.env.reset(seed=seed, options=options)

    def action(self, action: Any) -> np.ndarray:
        space = self.env.action_space
        assert isinstance(space, spaces.Box)
        values = np.asarray(action, dtype=np.float64)
        noise = self._noise.draw(space.shape)
        return np.clip(values + noise, space.low, space.high).astype(space.dtype)


class ObservationNoise(gym.ObservationWrapper):
    """Gaussian noise of σ ``sigma`` on the observation vector (see the module doc).

    A ``Dict`` observation gets one draw added to ``"observation"`` and the same draw to
    ``"achieved_goal"``; a ``Box`` observation gets it on the whole array. Results are
    clipped to the observation space's limits.
    """

    def __init__(self, env: gym.Env, sigma: float) -> None:
        super().__init__(env)
        space = env.observation_space
        if isinstance(space, spaces.Dict):
            if "observation" not in space.spaces:
                raise PerturbationError("observation noise needs an 'observation' key in the "
                                        f"observation space, got {list(space.spaces)}")
            self._box = space.spaces["observation"]
        else:
            self._box = space
        if not isinstance(self._box, spaces.Box):
            raise PerturbationError(f"observation noise needs a Box observation, got {self._box}")
        self._noise = _NoiseStream(sigma, OBSERVATION_NOISE_SALT, "observation noise")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        self._noise.reseed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observation(obs), info

    def _noisy(self, value: np.ndarray, noise: np.ndarray) -> np.ndarray:
        box = self._box
        assert isinstance(box, spaces.Box)
        return np.clip(np.asarray(value, dtype=np.float64) + noise, box.low, box.high
                       ).astype(box.dtype)

    def observation(self, observation: Any) -> Any:
        noise = self._noise.draw(self._box.shape)
        if isinstance(observation, Mapping):
            out = dict(observation)
            for key in ("observation", "achieved_goal"):
                if key in out:
                    out[key] = self._noisy(out[key], noise)
            return out
        return self._noisy(observation, noise)


class ObservationDelay(gym.Wrapper):
    """The policy sees the observation of ``delay`` steps ago (the reset's at first).

    Rewards, flags and ``info`` are those of the current step.
    """

    def __init__(self, env: gym.Env, delay: int) -> None:
        super().__init__(env)
        if not (isinstance(delay, int) and delay >= 0):
            raise PerturbationError(f"observation delay must be an int >= 0, got {delay!r}")
        self.delay = delay
        self._queue: deque[Any] = deque(maxlen=delay + 1)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._queue.clear()
        self._queue.extend([obs] * (self.delay + 1))
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._queue.append(obs)
        return self._queue[0], reward, terminated, truncated, info


class ActuatorLag(gym.ActionWrapper):
    """First-order lags and a steering bias on a normalised ``[acceleration, steering]``
    action, at the policy step (highway-env's perturbations of the steering and speed).

    Each channel ``c`` with time constant ``tau_c > 0`` holds, over a step of ``dt``
    seconds, the mean of the continuous response ``u' = (command - u) / tau_c``; the
    state ``u`` then moves to its value at the end of the step. ``steering_bias`` (in
    normalised units) is added to the steering after the lag; the env clips the result.

    Args:
        env: the env (its action space a Box of shape (2,)).
        dt: the policy step (s).
        acceleration_lag_s, steering_lag_s: time constants (s; 0: no lag).
        steering_bias: bias of the normalised steering.
    """

    def __init__(self, env: gym.Env, dt: float, acceleration_lag_s: float = 0.0,
                 steering_lag_s: float = 0.0, steering_bias: float = 0.0) -> None:
        super().__init__(env)
        space = env.action_space
        if not (isinstance(space, spaces.Box) and space.shape == (2,)):
            raise PerturbationError("steering and speed perturbations need a Box action of "
                                    f"shape (2,) [acceleration, steering], got {space}")
        if not (math.isfinite(dt) and dt > 0):
            raise PerturbationError(f"dt must be a finite positive number of seconds, got {dt!r}")
        self.dt = float(dt)
        self.lags = (float(acceleration_lag_s), float(steering_lag_s))
        self.steering_bias = float(steering_bias)
        self._state = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        self._state = np.zeros(2)
        return self.env.reset(seed=seed, options=options)

    def action(self, action: Any) -> np.ndarray:
        space = self.env.action_space
        assert isinstance(space, spaces.Box)
        command = np.clip(np.asarray(action, dtype=np.float64), space.low, space.high)
        held = command.copy()
        for channel, tau in enumerate(self.lags):
            if tau <= 0.0:
                self._state[channel] = command[channel]
                continue
            decay = math.exp(-self.dt / tau)
            gap = self._state[channel] - command[channel]
            held[channel] = command[channel] + gap * tau / self.dt * (1.0 - decay)
            self._state[channel] = command[channel] + gap * decay
        held[STEERING] += self.steering_bias
        return held.astype(space.dtype)


# ---------------------------------------------------------------------------- making envs
#: Perturbations field -> ParkingEnvConfig field, and the value the config gets.
_PARK_ENV_FIELDS: dict[str, tuple[str, Any]] = {
    "steer_bias_rad": ("steer_bias_rad", lambda v: v),
    "steer_lag_s": ("steer_lag_s", lambda v: v),
    "wheelbase_error": ("dynamics_wheelbase_scale", lambda v: 1.0 + v),
    "speed_lag_s": ("speed_lag_s", lambda v: v),
}


def perturbed_config(env_id: str, config: Mapping[str, Any] | None,
                     perturbations: Perturbations) -> dict[str, Any]:
    """``config`` with the perturbations that park_env simulates itself (unchanged for
    other ids).

    Raises:
        PerturbationError: ``config`` already sets one of those fields to a different
            value, or (highway-env) a wheelbase error, which it cannot simulate.
    """
    config = dict(config or {})
    if not is_park_env(env_id):
        if perturbations.wheelbase_error != 0.0:
            raise PerturbationError(
                f"--wheelbase-error is not supported in {env_id!r}: highway-env's "
                "kinematics take the wheelbase from the car's LENGTH, which is also its "
                "collision box (use a ParkEnv/... id)")
        return config
    for name, (key, convert) in _PARK_ENV_FIELDS.items():
        value = getattr(perturbations, name)
        if value == 0.0:
            continue
        wanted = convert(value)
        if key in config and config[key] != wanted:
            raise PerturbationError(f"the env config sets {key}={config[key]!r} and the "
                                    f"perturbation {name}={value!r} asks for {wanted!r}: "
                                    "give one of them")
        config[key] = wanted
    return config


def _highway_actuators(env: gym.Env, env_id: str, perturbations: Perturbations) -> gym.Env:
    """``env`` wrapped in :class:`ActuatorLag` for highway-env's steering and speed
    perturbations (read from its public ``action_type`` and ``config``)."""
    p = perturbations
    if p.steer_bias_rad == 0.0 and p.steer_lag_s == 0.0 and p.speed_lag_s == 0.0:
        return env
    u = env.unwrapped
    action_type = getattr(u, "action_type", None)
    steering_range = getattr(action_type, "steering_range", None)
    frequency = getattr(u, "config", {}).get("policy_frequency") if hasattr(u, "config") \
        else None
    if steering_range is None or not frequency:
        raise PerturbationError(f"steering and speed perturbations in {env_id!r} need "
                                "highway-env's ContinuousAction (steering_range) and "
                                "config['policy_frequency']")
    lo, hi = (float(v) for v in steering_range)
    bias = 2.0 * p.steer_bias_rad / (hi - lo)
    return ActuatorLag(env, 1.0 / float(frequency), p.speed_lag_s, p.steer_lag_s, bias)


def perturb(env: gym.Env, env_id: str, perturbations: Perturbations) -> gym.Env:
    """``env`` wrapped in the perturbations' wrappers: the actuators (highway-env only;
    park_env simulates them, see :func:`perturbed_config`), then action noise,
    observation noise and observation delay, outermost last.

    The policy's action gets the noise first, then the actuators act on it; the
    observation is measured with noise, then delivered late.
    """
    if not is_park_env(env_id):
        perturbed_config(env_id, None, perturbations)  # refuses what cannot be simulated
        env = _highway_actuators(env, env_id, perturbations)
    if perturbations.action_noise > 0.0:
        env = ActionNoise(env, perturbations.action_noise)
    if perturbations.obs_noise > 0.0:
        env = ObservationNoise(env, perturbations.obs_noise)
    if perturbations.obs_delay > 0:
        env = ObservationDelay(env, perturbations.obs_delay)
    return env


def make_perturbed_env(env_id: str, config: Mapping[str, Any] | None = None,
                       perturbations: Perturbations | None = None,
                       observation: Observation | None = None, **kwargs: Any) -> gym.Env:
    """:func:`agents.common.envs.make_env` with ``perturbations`` (see the module doc),
    seen through the learners' ``observation`` option
    (:meth:`agents.common.observations.Observation.make_env`; ``None``: the env's own).

    The perturbations wrap the option's env: observation noise and delay act on the goal
    dict's ``observation`` / ``achieved_goal`` (the ``"lidar"`` option's ``ranges`` and
    ``gear`` are measured clean, then delayed with the rest).

    highway-env builds its action type on the first reset, so a highway-env env with
    steering or speed perturbations is reset once (seed 0) before it is wrapped.

    Raises:
        EnvIdError: the id cannot be made.
        PerturbationError: a perturbation the env cannot simulate.
        ValueError: the config sets what the observation option sets.
    """
    p = perturbations or Perturbations()
    env = (observation or Observation()).make_env(
        env_id, perturbed_config(env_id, config, p), **kwargs)
    if not p.active:
        return env
    try:
        if not is_park_env(env_id) and getattr(env.unwrapped, "action_type", None) is None:
            env.reset(seed=0)
        return perturb(env, env_id, p)
    except BaseException:
        env.close()
        raise


# ---------------------------------------------------------------------------- CLI
#: flag -> (field, type, help)
_FLAGS: tuple[tuple[str, str, type, str], ...] = (
    ("--action-noise", "action_noise", float,
     "σ of Gaussian noise on the normalised action in [-1, 1], clipped (e.g. 0.1)"),
    ("--obs-noise", "obs_noise", float,
     "σ of Gaussian noise on the observation vector, in its scaled units (with the "
     "default scales 0.01 is 1 m in x, y and 0.05 m/s in vx, vy)"),
    ("--obs-delay", "obs_delay", int, "the policy sees the observation of K steps ago"),
    ("--steer-bias", "steer_bias_rad", float, "added to the applied steering angle (rad)"),
    ("--steer-lag", "steer_lag_s", float, "first-order steering lag, time constant (s)"),
    ("--wheelbase-error", "wheelbase_error", float,
     "simulated wheelbase is (1 + E) times the nominal one (park_env only)"),
    ("--speed-lag", "speed_lag_s", float,
     "first-order lag of the applied acceleration behind the command (s)"),
)


def add_perturbation_flags(parser: argparse.ArgumentParser) -> None:
    """The perturbation flags (all off by default): ``--action-noise`` ... ``--speed-lag``."""
    group = parser.add_argument_group(
        "perturbations", "a noisy world (all off by default; seeded by each episode's seed)")
    for flag, name, kind, text in _FLAGS:
        default = getattr(Perturbations(), name)
        group.add_argument(flag, dest=f"perturb_{name}", type=kind, default=default,
                           metavar="K" if kind is int else "X",
                           help=f"{text} (default {default:g})")


def perturbations_from_args(args: argparse.Namespace) -> Perturbations:
    """The :class:`Perturbations` of parsed :func:`add_perturbation_flags` (ValueError
    naming the field for a value out of range)."""
    return Perturbations(**{name: getattr(args, f"perturb_{name}") for _, name, _, _ in _FLAGS})
