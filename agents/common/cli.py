"""Command-line helpers every ``python -m agents ...`` command uses: the logging flags,
the progress flag, JSON-object arguments and options that set fields of a settings
dataclass (:class:`FieldFlag`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

#: The format of every command's log lines.
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


class HelpFormatter(argparse.RawDescriptionHelpFormatter,
                    argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` keeps the description's line breaks and shows every option's default
    (``(default: ...)``, argparse's own wording; options given ``default=SUPPRESS``, the
    required ones, show none)."""


def command_parser(prog: str, doc: str | None) -> argparse.ArgumentParser:
    """A parser for ``python -m prog`` described by the first paragraph of ``doc``; its
    ``--help`` shows the defaults (:class:`HelpFormatter`)."""
    return argparse.ArgumentParser(prog=f"python -m {prog}",
                                   description=(doc or "").split("\n\n")[0],
                                   formatter_class=HelpFormatter)


def add_logging_flags(parser: argparse.ArgumentParser, default_level: str = "WARNING") -> None:
    """``--log-level LEVEL`` (a :mod:`logging` level name, default ``default_level``) and
    ``--quiet`` (also spelled ``--no-progress``): no progress bar."""
    parser.add_argument("--log-level", default=default_level,
                        choices=("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"),
                        type=str.upper, help="logging level")
    parser.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true",
                        help="no progress bar")


def setup_logging(args: argparse.Namespace) -> None:
    """Configure the root logger from the parsed ``--log-level``."""
    logging.basicConfig(level=args.log_level.upper(), format=LOG_FORMAT)


def parse_command_line(parser: argparse.ArgumentParser,
                       argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv`` (default: ``sys.argv[1:]``) and set up logging from it."""
    args = parser.parse_args(argv)
    setup_logging(args)
    return args


def command_line(prog: str, argv: Sequence[str] | None) -> str:
    """The command as typed: ``python -m prog ARGS`` (for run records)."""
    return shlex.join(["python", "-m", prog, *(sys.argv[1:] if argv is None else argv)])


def positive_int(text: str) -> int:
    """An argparse type: an int >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_episode_flags(parser: argparse.ArgumentParser, episodes: int | None = None) -> None:
    """``--env`` (required), ``--episodes`` (>= 1; required without a default) and
    ``--seed`` (episode i uses seed S + i)."""
    parser.add_argument("--env", required=True, default=argparse.SUPPRESS,
                        help="env id, e.g. ParkEnv/Bay-v0 or parking-v0")
    parser.add_argument("--episodes", type=positive_int,
                        default=argparse.SUPPRESS if episodes is None else episodes,
                        required=episodes is None, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="episode i uses seed S + i")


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
    parser.add_argument("--config", default="{}",
                        help="JSON object: env config (park_env: gym.make keywords; "
                             "highway-env: its config dict)")
    parser.add_argument("--planner", default="{}", help="JSON object: PlannerSettings fields")
    parser.add_argument("--tracker", default="{}", help="JSON object: TrackerSettings fields")
    parser.add_argument("--expert", default="{}", help="JSON object: ExpertSettings fields")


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


@dataclass(frozen=True)
class FieldFlag:
    """A command-line option that sets one field of a settings dataclass.

    Attributes:
        flag: the option (``"--batch"``).
        field: the dataclass field it sets (``"batch_size"``); also the parsed
            namespace's attribute.
        type: argparse's ``type``: parses the option's text.
        help: the help text (argparse adds the default: the field's own).
        choices: the values allowed, listed in ``--help`` (``None``: any).
    """

    flag: str
    field: str
    type: Callable[[str], Any]
    help: str
    choices: tuple[str, ...] | None = None

    @property
    def metavar(self) -> str:
        """The value's name in ``--help``: the flag in capitals (``--eval-freq EVAL_FREQ``)."""
        return self.flag.lstrip("-").replace("-", "_").upper()


def _field_defaults(settings: type) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(settings)
            if f.default is not dataclasses.MISSING}


def add_field_flags(parser: argparse.ArgumentParser, flags: Sequence[FieldFlag],
                    *settings: type) -> None:
    """Add each of ``flags`` to ``parser``, its default the field's default in the first of
    the ``settings`` dataclasses that has the field (a tuple default is given as the text
    one would type, ``256,256``, which the flag's ``type`` parses).

    Raises:
        ValueError: no dataclass of ``settings`` has a default for a flag's field.
    """
    defaults = [_field_defaults(s) for s in settings]
    for f in flags:
        owner = next((d for d in defaults if f.field in d), None)
        if owner is None:
            raise ValueError(f"{f.flag}: no default for field {f.field!r} in "
                             f"{', '.join(s.__name__ for s in settings)}")
        default = owner[f.field]
        if isinstance(default, tuple):
            default = ",".join(map(str, default))
        parser.add_argument(f.flag, dest=f.field, type=f.type, default=default,
                            choices=f.choices, metavar=None if f.choices else f.metavar,
                            help=f.help)


def field_values(args: argparse.Namespace, flags: Sequence[FieldFlag],
                 settings: type) -> dict[str, Any]:
    """The parsed values of those ``flags`` whose field the dataclass ``settings`` has, by
    field name: keyword arguments of ``settings``."""
    names = {f.name for f in dataclasses.fields(settings)}
    return {f.field: getattr(args, f.field) for f in flags if f.field in names}
