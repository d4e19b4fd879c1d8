"""``python -m agents.collect``: the entry point of :mod:`agents.learning.collect`."""

from agents.learning.collect import main

if __name__ == "__main__":
    raise SystemExit(main())
