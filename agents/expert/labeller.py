"""The expert's action for whatever state the car is in: labels for DAgger.

:class:`ExpertLabeller` wraps an :class:`~agents.expert.policy.ExpertPolicy` and is
called at every state an episode visits, whoever drives (the learner, the expert, or a
mixture). The expert holds a plan and its tracking controller; a state is labelled with
the tracker's command on that plan as long as the car stays inside the plan's *tube*
(lateral error at most :attr:`LabelSettings.tube_m`, heading error at most
:attr:`LabelSettings.tube_rad`). A state outside the tube is labelled by replanning
from it: the expert forgets its plan (:meth:`ExpertPolicy.reset`), reads the scene with
the car where it is now and plans, exactly as at the start of an episode, and the label
is the first command of the new plan's tracker. So is a state where the expert would
hold still off the goal (the learner stopped at the plan's end outside the strict
parking test after the expert's corrections were spent): holding still is the expert's
end of *its* episode, not its action for the learner's state. So every label is the expert's action
for that state, and the planner (0.1–1 s a call) runs only when the learner has left
the plan, not at every step.

With :attr:`LabelSettings.rest_speed`, a state where a step of the learner left the car
(nearly) at rest is labelled by a plan made for it too, even inside the tube. At rest is
where the expert's plan decides the gear and which way round the car goes, and a held
plan decides it by its phase (before or after a cusp), which the learner cannot see: a
learner stopped mid-manoeuvre would be labelled by the plan it has fallen out of, and
two stops at one state by two plans.

With :attr:`LabelSettings.keep_gear_speed`, a car moving faster than that is labelled by
plans that begin in the gear it moves in: a new plan made for a moving car (it left the
tube) drives on and turns back later rather than braking at once, and a car moving
against the gear of the plan's segment (the learner chose the other of two manoeuvres
of about equal length) is labelled by such a plan, not by the held plan's hard braking.
A plan starts from rest, so the gear is the one thing about the car's motion that a plan
from a moving car must keep; where no plan in that gear converges, a plan in either gear
labels the state.

The labeller's expert keeps the margins of an unperturbed car
(:attr:`LabelSettings.fixed_margin`). Left to itself it reads every step as its own: the
gap between its command and the learner's steering as steering noise, the learner's
deviations as its tracking errors, and it grows its error bound and curvature margin
(:mod:`agents.expert.margin`), slowing down and braking to replan, until its labels
creep or stand still wherever a learner has driven, or the noise of
``agents.dagger --expert-noise`` has acted.

The tube is tighter than the expert's own replanning thresholds (``replan_error_m``,
``replan_heading_rad``), so the expert never starts its brake-then-replan manoeuvre for
a tracking error while labelling: that manoeuvre exists because the planner plans from
rest, and the labeller replans at once instead. When no plan can be made (the expert
gives up, e.g. from a pose in collision) the label is the expert's brake-and-hold, and
planning is tried again after :attr:`LabelSettings.retry_steps` labels, unless nothing
the planner reads has changed since (the same scene, the car in the same state): the
planner is deterministic, so it would fail there again. An expert that gave up at rest
and holds still thus plans once, not every few steps to the episode's end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from agents.expert.policy import ExpertPolicy, ExpertSettings
from agents.expert.tracking import TrackerSettings
from park_env.checks import check_count, check_non_negative, check_positive
from planner import PlannerSettings

#: Where a label came from: the plan being tracked, a plan made for this state, or no
#: plan (brake and hold).
LabelSource = Literal["tracked", "replanned", "no_plan"]
LABEL_SOURCES: tuple[str, ...] = ("tracked", "replanned", "no_plan")


@dataclass(frozen=True)
class LabelSettings:
    """When :class:`ExpertLabeller` replans (lengths in m, angles in rad).

    Attributes:
        tube_m: largest lateral distance from the plan (m) at which the plan's tracker
            still labels the state; beyond it the expert replans from the state.
        tube_rad: largest heading error from the plan (rad), likewise.
        retry_steps: after the expert found no plan, labels (of brake-and-hold) before
            planning is tried again.
        rest_speed: replan from a state where the learner's step left the car at most
            this fast (m/s), inside the tube too (``None``: never; see the module doc).
        keep_gear_speed: above this speed (m/s) the labels come from plans that begin in
            the gear the car moves in (``None``: plans of either gear; see the module doc).
        fixed_margin: the expert's error bound and curvature margin stay those of an
            unperturbed car (``ExpertSettings.noise_curvature_share`` and the margin
            rule's ``observed_factor`` and ``curvature_noise_gain_m2`` set to 0), rather
            than grow with what the learner's steps look like to it (module doc).
    """

    tube_m: float = 0.3
    tube_rad: float = math.radians(10.0)
    retry_steps: int = 5
    rest_speed: float | None = None
    keep_gear_speed: float | None = None
    fixed_margin: bool = True

    def __post_init__(self) -> None:
        check_positive(self, ("tube_m", "tube_rad"))
        check_count(self, ("retry_steps",))
        if self.rest_speed is not None:
            check_non_negative(self, ("rest_speed",))
        if self.keep_gear_speed is not None:
            check_non_negative(self, ("keep_gear_speed",))


@dataclass(frozen=True)
class Label:
    """The expert's action for one state.

    Attributes:
        action: the env action (normalised, as ``env.step`` takes it).
        source: one of :data:`LABEL_SOURCES`.
        planning_time_s: wall time spent planning for this label (s; 0 when tracked).
        speed: the car's signed speed at the labelled state (m/s).
    """

    action: np.ndarray
    source: LabelSource
    planning_time_s: float = 0.0
    speed: float = 0.0


class ExpertLabeller:
    """Labels the states of ``env`` with the expert's actions (see the module doc).

    Call :meth:`reset` after each ``env.reset`` and :meth:`label` at each state, before
    the step.

    Args:
        env: the env (the expert reads its internals).
        planner_settings, tracker_settings, expert_settings: the expert's settings.
        settings: the tube, the retry interval, the rest speed and the fixed margin.

    Raises:
        ValueError: the tube is wider than the expert's own replanning thresholds.
    """

    def __init__(self, env: gym.Env, planner_settings: PlannerSettings | None = None,
                 tracker_settings: TrackerSettings | None = None,
                 expert_settings: ExpertSettings | None = None,
                 settings: LabelSettings | None = None) -> None:
        self.settings = settings or LabelSettings()
        expert_settings = expert_settings or ExpertSettings()
        if (self.settings.tube_m > expert_settings.replan_error_m
                or self.settings.tube_rad > expert_settings.replan_heading_rad):
            raise ValueError(
                f"the labelling tube ({self.settings.tube_m} m, "
                f"{math.degrees(self.settings.tube_rad):.1f} deg) must lie inside the "
                f"expert's replanning thresholds ({expert_settings.replan_error_m} m, "
                f"{math.degrees(expert_settings.replan_heading_rad):.1f} deg)")
        if self.settings.fixed_margin:
            expert_settings = replace(
                expert_settings, noise_curvature_share=0.0,
                margin=replace(expert_settings.margin, observed_factor=0.0,
                               curvature_noise_gain_m2=0.0))
        self.expert = ExpertPolicy(env, planner_settings, tracker_settings=tracker_settings,
                                   settings=expert_settings)
        self._since_failure = 0
        self._failed_at: tuple | None = None  # what the planner read when it last failed

    def reset(self) -> None:
        """A new episode: forget the plan."""
        self.expert.reset()
        self._since_failure = 0
        self._failed_at = None

    def label(self, observation: Any, learner_drove: bool = False) -> Label:
        """The expert's action for the env's state now (``observation`` is only used for
        its batch shape, as the expert reads the env itself); ``learner_drove``: the
        step into this state was the learner's (see :attr:`LabelSettings.rest_speed`)."""
        expert = self.expert
        speed = expert.adapter.state().speed
        if expert.info.gave_up:
            self._since_failure += 1
            if self._since_failure < self.settings.retry_steps:
                return Label(self._act(observation), "no_plan", speed=speed)
            failed = self._failed_at
            if failed is not None and self._planner_input() == failed:
                self._since_failure = 0  # nothing changed: the plan would fail again
                return Label(self._act(observation), "no_plan", speed=speed)
            return self._replan(observation, speed)  # try again from here
        calls = expert.info.planner_calls
        spent = expert.info.planning_time_s
        action = self._act(observation)
        if expert.info.planner_calls == calls:  # the plan it holds gave the command
            error = expert.tracking_error
            inside = error is None or (abs(error.lateral_m) <= self.settings.tube_m
                                       and abs(error.heading_rad) <= self.settings.tube_rad)
            rest = self.settings.rest_speed
            stopped_by_learner = rest is not None and learner_drove and abs(speed) <= rest
            keep = self.settings.keep_gear_speed
            gear = expert.plan_direction
            against_plan = keep is not None and gear is not None and gear * speed < -keep
            if (inside and not stopped_by_learner and not against_plan
                    and not (expert.done and not expert.adapter.is_parked())):
                return Label(action, "tracked", speed=speed)
            # left the tube, stopped by the learner, moving against the plan's gear, or
            # the expert holds still off the goal (its corrections of the plan it was
            # tracking are spent): plan from this state
            return self._replan(observation, speed)
        return self._outcome(action, expert.info.planning_time_s - spent, speed)

    def _replan(self, observation: Any, speed: float) -> Label:
        """The first command of a new plan from this state: one that begins in the car's
        gear when it moves faster than ``keep_gear_speed``, else (or when there is no
        such plan) one of either gear."""
        expert = self.expert
        keep = self.settings.keep_gear_speed
        planning = 0.0
        if keep is not None and abs(speed) > keep:
            expert.reset(first_direction=1 if speed > 0 else -1)
            action = self._act(observation)
            if not expert.info.gave_up:
                return self._outcome(action, expert.info.planning_time_s, speed)
            planning = expert.info.planning_time_s
        expert.reset()
        action = self._act(observation)
        return self._outcome(action, planning + expert.info.planning_time_s, speed)

    def _outcome(self, action: np.ndarray, planning_s: float, speed: float) -> Label:
        """The label of a state for which the expert has just planned."""
        if self.expert.info.gave_up:
            self._since_failure = 0
            self._failed_at = self._planner_input()
            return Label(action, "no_plan", planning_s, speed=speed)
        return Label(action, "replanned", planning_s, speed=speed)

    def _planner_input(self) -> tuple | None:
        """What the expert plans from now: the scene it reads (start pose, goal,
        obstacles, vehicle) and the car's state; ``None`` when the env cannot be read
        (the expert then says why when it tries)."""
        adapter = self.expert.adapter
        try:
            return adapter.scenario(), adapter.state()
        except Exception:  # noqa: BLE001 - the planning attempt reports the error
            return None

    def _act(self, observation: Any) -> np.ndarray:
        return np.asarray(self.expert(observation), dtype=np.float32)

