"""``python -m agents.train_bc``: the entry point of :mod:`agents.learning.train_bc`."""

from agents.learning.train_bc import main

if __name__ == "__main__":
    raise SystemExit(main())
