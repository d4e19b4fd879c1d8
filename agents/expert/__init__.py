"""The planner as an expert driver.

* :mod:`agents.expert.tracking` — :class:`~agents.expert.tracking.TrackingController`:
  a planned trajectory to ``[acceleration, steering]`` commands.
* :mod:`agents.expert.adapters` — :func:`~agents.expert.adapters.make_adapter`: state,
  scenario and action mapping of park_env's ``ParkingEnv`` and highway-env's
  ``parking-v0``.
* :mod:`agents.expert.policy` — :class:`~agents.expert.policy.ExpertPolicy`: plan on each
  episode, track, replan, fall back.
* :mod:`agents.expert.labeller` — :class:`~agents.expert.labeller.ExpertLabeller`: the
  expert's action for any state the car is in (DAgger's labels).
"""
