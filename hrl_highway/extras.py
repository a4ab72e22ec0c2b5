"""Optional dependencies: the packages of the extras, imported only where they are used.

The core install (``pip install hrl-highway``) trains, evaluates, records videos and writes the report. The
extras of ``pyproject.toml`` add what only some users need:

=========  ===========================  =======================================================
extra      packages                     used by
=========  ===========================  =======================================================
stats      rliable (with pandas < 3)    :func:`hrl_highway.stats.iqm_and_interval`, ``curves``
tune       optuna                       ``hrl-highway tune`` (:mod:`hrl_highway.tune`)
cluster    ray                          ``curves``, ``tune`` and ``sweep`` on Ray (:mod:`hrl_highway.cluster`)
=========  ===========================  =======================================================

Their modules are imported inside the functions that need them, through :func:`require`, so a missing extra
fails there with an error that names it, and never at ``import hrl_highway``.
"""

from __future__ import annotations

import importlib
from types import ModuleType


class MissingExtraError(ImportError, RuntimeError):
    """An optional package is not installed. An ``ImportError`` for library users, and a ``RuntimeError`` so
    that the command line reports it in one line (``hrl-highway: error: ...``) like its other errors."""


def install_hint(extra: str) -> str:
    """
    :param extra: the name of an extra of ``pyproject.toml``
    :return: the command that installs it, e.g. ``pip install "hrl-highway[tune]"``
    """
    return f'pip install "hrl-highway[{extra}]"'


def require(module: str, extra: str, purpose: str) -> ModuleType:
    """Import a module of an optional extra.

    :param module: the module, e.g. ``"optuna"``
    :param extra: the extra that installs it
    :param purpose: what needs it, for the message
    :return: the module
    :raises MissingExtraError: naming the module, what needs it and the install command of the extra
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise MissingExtraError(
            f"{purpose} needs {module.split('.')[0]}, which is not installed ({error}): {install_hint(extra)} "
            f"(from a checkout: pip install \".[{extra}]\")", name=module) from error


def available(module: str) -> bool:
    """Whether an optional module can be imported (without importing it twice when it can)."""
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True
