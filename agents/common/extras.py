"""The optional parts of the install (pyproject.toml's extras) and the one-line error a
command gives when it needs one that is not installed.

The core install (``pip install -e .``) runs the planner, the envs, the expert and
``agents.evaluate`` / ``agents.demo`` with it. The learned policies need the ``rl`` extra
(torch, Stable-Baselines3, sb3-contrib, TensorBoard) and datasets the ``data`` extra
(Minari, Ray). Commands call :func:`require` before they start any work or worker, so a
missing extra ends in one message naming the extra, not in a traceback.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from types import MappingProxyType

#: Module (as imported) -> the extra of pyproject.toml that installs it.
EXTRA_OF_MODULE: Mapping[str, str] = MappingProxyType({
    "torch": "rl",
    "stable_baselines3": "rl",
    "sb3_contrib": "rl",
    "tensorboard": "rl",
    "minari": "data",
    "ray": "data",
    "imageio_ffmpeg": "video",
})


class MissingExtraError(ImportError):
    """A command needs modules of an extra that is not installed; the message names the
    modules, the extra and the ``pip install`` line that adds it."""


def install_command(extras: tuple[str, ...]) -> str:
    """The pip line that installs ``extras`` into this checkout, e.g.
    ``pip install -e '.[rl,data]'``."""
    return f"pip install -e '.[{','.join(extras)}]'"


def is_installed(module: str) -> bool:
    """Whether the top-level ``module`` can be imported (found without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # blocked, or in sys.modules as None
        return False


def require(what: str, *modules: str, hint: str = "") -> None:
    """Raise :class:`MissingExtraError` unless every one of ``modules`` is installed.

    Args:
        what: who needs them, for the message (e.g. ``"agents.train_bc"``).
        modules: top-level module names; each must be in :data:`EXTRA_OF_MODULE`.
        hint: appended to the message (e.g. how to do without).

    Raises:
        MissingExtraError: one line: ``WHAT needs M1, M2 (the 'rl' extra): pip install
            -e '.[rl]'`` plus the hint.
        KeyError: a module of no extra (a programming error).
    """
    missing = [m for m in modules if not is_installed(m)]
    if not missing:
        return
    extras = tuple(dict.fromkeys(EXTRA_OF_MODULE[m] for m in missing))
    named = " and ".join(f"'{e}'" for e in extras)
    message = (f"{what} needs {', '.join(missing)}, not installed (the {named} "
               f"extra{'s' if len(extras) > 1 else ''}): {install_command(extras)}")
    raise MissingExtraError(message + (f"; {hint}" if hint else ""))
