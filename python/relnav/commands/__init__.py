"""The commands of the ``relnav`` program, one module each.

Every module here has ``register(subparsers)``, which adds the command's
parser with all of its flags and returns it, ``run(args) -> int``, which
does what the command does and returns the exit status, and ``OUTPUTS``,
which names the arguments that are outputs and their kind
(:func:`relnav.safeio.guard_command` checks them against every other path
argument, the inputs, before ``run``).
:mod:`relnav.cli` builds the program's parser from :data:`COMMANDS`, in
this order (the order ``relnav --help`` lists them), and reports errors.

A command module parses and prints; the work is done by the library
modules it calls (:mod:`relnav.streaming`, :mod:`relnav.evaluate`,
:mod:`relnav.calibrate`, ...), which know nothing of argparse. A command
module imports its library modules inside ``run``, so that building the
parser stays cheap and ``relnav run`` never loads what it does not use.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["COMMANDS", "modules"]

COMMANDS = (
    "run",
    "eval",
    "demo",
    "import_",
    "calibrate",
    "reproduce",
    "simulate",
    "flow",
    "faults",
    "sweep",
    "export",
    "live",
)
"""The command modules (``import_``: the ``import`` command, a keyword in Python)."""


def modules() -> list[ModuleType]:
    """The command modules, in :data:`COMMANDS` order."""
    return [importlib.import_module(f"relnav.commands.{name}") for name in COMMANDS]
