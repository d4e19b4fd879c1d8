"""Shared plumbing of the agents commands: CLI flags and logging, env making, the learners'
observation option, worker processes and run provenance."""
