"""The command-line options ``agents.train_rl``, ``agents.train_bc`` and ``agents.dagger``
share: the same settings fields, spelt and explained the same way in each command."""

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

#: Step-size schedules of a fit (``FitSettings.lr_decay``).
LR_DECAYS = ("none", "cosine")

#: Options of the imitation commands (``train_bc``, ``dagger``): fields of ``FitSettings``.
IMITATION_FLAGS = (
    FieldFlag("--lr-decay", "lr_decay", str,
              "step-size schedule of each fit: none, or cosine (from --lr to 0 over the "
              "fit's gradient steps)", choices=LR_DECAYS),
    FieldFlag("--gear-weight", "gear_weight", float,
              "weight of the gear classifier's cross-entropy (with --gear-head)"),
    FieldFlag("--near-weight", "near_weight", float,
              "a label whose shortest range beam reads at most --near-range counts 1 + this "
              "many times in the loss (lidar observation; 0: all alike)"),
    FieldFlag("--near-range", "near_range", float,
              "that reading, a fraction of the beam range (0.1: 3 m in parking-v0)"),
)
GEAR_HEAD_HELP = ("fit a two-mode actor: the gear (forward or reverse) classified and the "
                  "action regressed for that gear (agents.policies.gear)")
START_HEADS_HELP = ("with --gear-head: a car at rest takes its action from two heads of its "
                    "own, one per gear, fitted to the labels at rest only")
