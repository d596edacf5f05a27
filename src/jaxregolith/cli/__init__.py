"""The ``jaxregolith`` command line.

Each sub-command lives in its own module with a ``register(subparsers)`` function that adds its
parser and sets ``func``; this module only wires them together. Errors meant for the user are
raised as :class:`CLIError` (or ``ValueError``/``FileNotFoundError``) and printed as one line with
a non-zero exit status, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Sub-command modules, in the order --help lists them.
_COMMANDS = ("predict", "sweep", "calibrate", "dem")


class CLIError(Exception):
    """An error in the user's input; printed as ``jaxregolith: error: <message>``."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxregolith",
        description=(
            "Differentiable lunar-regolith excavation: predict the torque of a swing-arm "
            "sampling shovel (Jin et al., Aerospace 2025), sweep parameters, calibrate soil "
            "parameters from torque curves, and run a sphere DEM. Units are SI; angles are in "
            "degrees on the command line."
        ),
    )
    from jaxregolith import __version__

    parser.add_argument("--version", action="version", version=f"jaxregolith {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS:
        try:
            module = importlib.import_module(f"jaxregolith.cli.{name}")
        except ModuleNotFoundError as exc:  # a sub-command not built yet
            if exc.name == f"jaxregolith.cli.{name}":
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    # one XLA host device per core, before JAX's first computation: the DEM shares its force
    # loop over them (JAXREGOLITH_CPU_DEVICES=1 keeps one)
    from jaxregolith._xla import cpu_devices

    cpu_devices()
    try:
        return int(args.func(args) or 0)
    except (CLIError, ValueError, FileNotFoundError) as exc:
        print(f"jaxregolith {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxregolith {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
