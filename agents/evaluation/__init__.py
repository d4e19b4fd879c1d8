"""Evaluating policies.

* :mod:`agents.evaluation.rollout` — one seeded episode (:func:`run_episode`).
* :mod:`agents.evaluation.summary` — the summary of many (:func:`summarise`), the one
  that ``agents.evaluate``, the benchmark and ``agents.train_rl`` report.
* :mod:`agents.evaluation.evaluate` — ``python -m agents.evaluate``: a policy on seeded
  episodes of an env, a report and optionally a video.
* :mod:`agents.evaluation.video` — small GIF / MP4 files of episodes.
"""
