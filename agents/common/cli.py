"""Command-line helpers every ``python -m agents ...`` command uses: the logging flags,
the progress flag and JSON-object arguments."""

from __future__ import annotations

import argparse
import json
import logging
from typing import Any

#: The format of every command's log lines.
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


def command_parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """A parser for ``python -m prog`` described by the first paragraph of ``doc``."""
    return argparse.ArgumentParser(prog=f"python -m {prog}",
                                   description=(doc or "").split("\n\n")[0],
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def add_logging_flags(parser: argparse.ArgumentParser, default_level: str = "WARNING") -> None:
    """``--log-level LEVEL`` (a :mod:`logging` level name, default ``default_level``)."""
    parser.add_argument("--log-level", default=default_level,
                        help=f"logging level (default {default_level})")


def setup_logging(args: argparse.Namespace) -> None:
    """Configure the root logger from the parsed ``--log-level``."""
    logging.basicConfig(level=args.log_level.upper(), format=LOG_FORMAT)


def json_object(text: str | None, name: str) -> dict[str, Any]:
    """Parse a JSON object given on the command line (``SystemExit`` naming ``--name``)."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise SystemExit(f"--{name}: not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise SystemExit(f"--{name}: expected a JSON object, got {type(value).__name__}")
    return value


def add_settings_flags(parser: argparse.ArgumentParser) -> None:
    """``--config``, ``--planner``, ``--tracker``, ``--expert``: JSON objects of settings."""
    parser.add_argument("--config", help="JSON object: env config (park_env: keywords)")
    parser.add_argument("--planner", help="JSON object: PlannerSettings fields")
    parser.add_argument("--tracker", help="JSON object: TrackerSettings fields")
    parser.add_argument("--expert", help="JSON object: ExpertSettings fields")


def parse_net(text: str) -> tuple[int, ...]:
    """``"256,256"`` -> ``(256, 256)``."""
    try:
        widths = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        message = f"--net: expected widths like 256,256, got {text!r}"
        raise argparse.ArgumentTypeError(message) from None
    if not widths or any(w < 1 for w in widths):
        raise argparse.ArgumentTypeError(f"--net: expected positive widths, got {text!r}")
    return widths
