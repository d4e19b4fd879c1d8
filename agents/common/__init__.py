"""Shared plumbing of the agents commands: CLI flags and logging, env making, worker
processes and run provenance."""
