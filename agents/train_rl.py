"""``python -m agents.train_rl``: the entry point of :mod:`agents.learning.train_rl`."""

from agents.learning.train_rl import main

if __name__ == "__main__":
    raise SystemExit(main())
