"""``python -m agents.evaluate``: the entry point of :mod:`agents.evaluation.evaluate`."""

from agents.evaluation.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
