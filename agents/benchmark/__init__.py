"""The benchmark: every parking method on the same seeded episodes of every scene.

* :mod:`agents.benchmark.scenes` — the scenes.
* :mod:`agents.benchmark.methods` — the method registry (one entry a method).
* :mod:`agents.benchmark.run` — ``python -m agents.benchmark``: run, tables, resume.
* :mod:`agents.benchmark.plots` — the figures.
"""
