"""Policies and the one contract they meet.

* :mod:`agents.policies.contract` — :class:`~agents.policies.contract.ParkingPolicy` and
  :class:`~agents.policies.contract.PolicyInfo`: what the rollout relies on.
* :mod:`agents.policies.factory` — :func:`~agents.policies.factory.make_policy`: the
  expert or a learned model by name.
* :mod:`agents.policies.sb3` — learned policies (RL and BC) as SB3 models: build, load,
  run.
* :mod:`agents.policies.standardise` — observation standardisation inside an SB3 policy.
* :mod:`agents.policies.gear` — the imitation learners' two-mode actor: a gear
  classified, the action regressed for that gear.
* :mod:`agents.policies.symmetric` — a learned policy made exactly symmetric in
  ``parking-v0``'s lot: the middle action of the four images of what it sees.
"""
