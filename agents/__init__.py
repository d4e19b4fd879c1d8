"""agents: the planner as an expert in park_env and highway-env.

* :mod:`agents.tracking` — :class:`TrackingController`: a planned trajectory to
  ``[acceleration, steering]`` commands (split at cusps, speed profile, LQR on the
  path-error dynamics in both gears).
* :mod:`agents.adapters` — :func:`make_adapter`: state, scenario and action mapping of
  park_env's ``ParkingEnv`` and highway-env's ``parking-v0``.
* :mod:`agents.expert` — :class:`ExpertPolicy`: plan on each episode, track, replan,
  fall back; SB3's ``predict`` signature.
* :mod:`agents.evaluate` — ``python -m agents.evaluate``: seeded episodes, success,
  strict parking, crashes, path length, cusps, planning time; ``--video`` GIF / MP4.
* :mod:`agents.video` — small GIF / MP4 files of episodes (subsampled, scaled down).
* :mod:`agents.collect` — ``python -m agents.collect``: expert rollouts as a Minari
  dataset, in worker processes or on Ray, written atomically.
* :mod:`agents.train_rl` — ``python -m agents.train_rl``: the SB3 SAC / TQC + HER baseline.
* :mod:`agents.train_bc` — ``python -m agents.train_bc``: behaviour cloning from a Minari
  dataset into an SB3 policy (:mod:`agents.standardise` scales its inputs);
  :mod:`agents.bc_policy` loads and runs either kind of learned policy.
* :mod:`agents.methods` — the methods compared: SCvx expert (two initialisations), the
  obstacle-blind Reeds–Shepp tracker, SB3, BC.
* :mod:`agents.benchmark` — ``python -m agents.benchmark``: every method on the same seeded
  episodes of six scenes; tables, and plots by :mod:`agents.benchmark_plots`.

Names are imported lazily, so ``import agents`` stays light.
"""

from __future__ import annotations

from typing import Any

_EXPORTS = {
    "ExpertPolicy": "agents.expert",
    "ExpertSettings": "agents.expert",
    "TrackingController": "agents.tracking",
    "TrackerSettings": "agents.tracking",
    "Reference": "agents.tracking",
    "VehicleState": "agents.tracking",
    "EnvReadError": "agents.adapters",
    "make_adapter": "agents.adapters",
    "ParkEnvAdapter": "agents.adapters",
    "HighwayEnvAdapter": "agents.adapters",
    "CollectSettings": "agents.collect",
    "VideoSettings": "agents.video",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
