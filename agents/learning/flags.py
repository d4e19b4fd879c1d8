"""The command-line options ``agents.train_rl`` and ``agents.train_bc`` share: the same
settings fields, spelt and explained the same way in both commands."""

from __future__ import annotations

from agents.common.cli import FieldFlag, parse_net

#: Network, optimiser and torch options (fields of both commands' settings).
TRAINING_FLAGS = (
    FieldFlag("--net", "net_arch", parse_net, "hidden layer widths, e.g. 256,256"),
    FieldFlag("--batch", "batch_size", int, "transitions per gradient step"),
    FieldFlag("--lr", "learning_rate", float, "Adam step size"),
    FieldFlag("--threads", "threads", int, "torch CPU threads (None: torch's default)"),
    FieldFlag("--device", "device", str, "torch device"),
)
