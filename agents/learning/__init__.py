"""Learning from the expert and from reward.

* :mod:`agents.learning.collect` — ``python -m agents.collect``: expert rollouts as a
  Minari dataset.
* :mod:`agents.learning.train_rl` — ``python -m agents.train_rl``: the SB3 SAC / TQC + HER
  baseline.
* :mod:`agents.learning.train_bc` — ``python -m agents.train_bc``: behaviour cloning from
  a Minari dataset into an SB3 policy.
* :mod:`agents.learning.dagger` — ``python -m agents.dagger``: DAgger, the learner drives
  and the expert labels every state it visits (:mod:`agents.expert.labeller`).
* :mod:`agents.learning.labels` — DAgger's label store: each round's Minari dataset, the
  label budget, and the rounds aggregated for a fit.
* :mod:`agents.learning.symmetry` — parking-v0's mirror images of labels.
"""
