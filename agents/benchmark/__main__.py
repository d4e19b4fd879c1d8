"""``python -m agents.benchmark``: see :mod:`agents.benchmark.run`."""

from agents.benchmark.run import main

if __name__ == "__main__":
    raise SystemExit(main())
