"""``python -m agents.dagger``: the entry point of :mod:`agents.learning.dagger`."""

from agents.learning.dagger import main

if __name__ == "__main__":
    raise SystemExit(main())
