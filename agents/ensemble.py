"""``python -m agents.ensemble``: the entry point of :mod:`agents.policies.ensemble`."""

from agents.policies.ensemble import main

if __name__ == "__main__":
    raise SystemExit(main())
