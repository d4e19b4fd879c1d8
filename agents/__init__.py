"""agents: the planner as an expert in park_env and highway-env, learned baselines, and
the benchmark that compares them.

* :mod:`agents.common` — CLI flags and logging, env making, worker processes, provenance.
* :mod:`agents.expert` — the tracking controller, env adapters and the expert policy.
* :mod:`agents.policies` — the policy contract (:class:`ParkingPolicy`,
  :class:`PolicyInfo`), the policy factory, SB3 / BC model loading, standardisation.
* :mod:`agents.evaluation` — the rollout, episode summaries, the evaluate command, videos.
* :mod:`agents.learning` — dataset collection, RL and BC training.
* :mod:`agents.benchmark` — scenes, the method registry, the run, the plots.

``python -m agents <command>`` runs any command (:mod:`agents.__main__`). Names are
imported lazily, so ``import agents`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ExpertPolicy": "agents.expert.policy",
    "ExpertSettings": "agents.expert.policy",
    "TrackingController": "agents.expert.tracking",
    "TrackerSettings": "agents.expert.tracking",
    "Reference": "agents.expert.tracking",
    "VehicleState": "agents.expert.tracking",
    "EnvReadError": "agents.expert.adapters",
    "make_adapter": "agents.expert.adapters",
    "ParkEnvAdapter": "agents.expert.adapters",
    "HighwayEnvAdapter": "agents.expert.adapters",
    "ParkingPolicy": "agents.policies.contract",
    "PolicyInfo": "agents.policies.contract",
    "make_policy": "agents.policies.factory",
    "make_env": "agents.common.envs",
    "run_episode": "agents.evaluation.rollout",
    "summarise": "agents.evaluation.summary",
    "CollectSettings": "agents.learning.collect",
    "VideoSettings": "agents.evaluation.video",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
