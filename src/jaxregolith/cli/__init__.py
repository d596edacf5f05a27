"""The ``jaxregolith`` command line.

Each sub-command lives in its own module with a ``register(subparsers)`` function that adds its
parser and sets ``func``; this module only wires them together and sets up the process: float64
(files get full precision) and one XLA host device per core (the DEM shares its force loop over
them), before JAX's first computation.

Exit status: 0 on success; 2 for input the user got wrong (an
:class:`~jaxregolith.errors.InputError`, of which :class:`CLIError` is one), printed as one line
``jaxregolith <sub-command>: error: <message>``; 3 for a simulation the engine stopped with
a reason (a diverging step, a mesh wall's contact slots overflowing), printed as one line
``jaxregolith <sub-command>: stopped: <message>``; 4 when some of a study's cases or an
excavation's replicates failed twice (the others are kept; the line names each failed one and
its error; running the command again retries them); 130 when interrupted (Ctrl-C, SIGINT) and 143 on
SIGTERM -- both raised as exceptions in the main thread, so that a long run saves its
checkpoint on the way out (``dem excavate`` resumes from it when run again). Any other
exception is a bug and keeps its traceback (status 1).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

import jax

from jaxregolith import __version__
from jaxregolith._xla import cpu_devices, enable_compile_cache
from jaxregolith.cli import calibrate, dem, predict, sweep
from jaxregolith.cli._common import CLIError, OneLineParser
from jaxregolith.dem.driver import DEMDivergenceError, SlotOverflowError
from jaxregolith.errors import InputError
from jaxregolith.scenes.tasks import TasksFailed

__all__ = ["CLIError", "Terminated", "build_parser", "main"]

# Sub-command modules, in the order --help lists them.
_COMMANDS = (predict, sweep, calibrate, dem)


class Terminated(Exception):
    """SIGTERM, raised in the main thread while a command runs (see the module docstring)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="jaxregolith",
        description=(
            "Differentiable lunar-regolith excavation: predict the torque of a swing-arm "
            "sampling shovel (Jin et al., Aerospace 2025), sweep parameters, calibrate soil "
            "parameters from torque curves, and run a sphere DEM. Units are SI; angles are in "
            "degrees on the command line."
        ),
    )
    parser.add_argument("--version", action="version", version=f"jaxregolith {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _COMMANDS:
        module.register(sub)
    return parser


def _command_name(args) -> str:
    """``jaxregolith calibrate``, ``jaxregolith dem excavate``: the sub-command the user typed."""
    words = ["jaxregolith"]
    if getattr(args, "command", None):
        words.append(args.command)
    if getattr(args, "dem_command", None):
        words.append(args.dem_command)
    return " ".join(words)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named for the sub-command they were given to, not the top-level parser
        name = _command_name(args)
        parser.exit(2, f"{name}: error: unrecognized arguments: {' '.join(extra)} "
                       f"(see {name} --help)\n")
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    name = _command_name(args)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        jax.config.update("jax_enable_x64", True)
        cpu_devices()
        enable_compile_cache()
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except (DEMDivergenceError, SlotOverflowError) as exc:
        print(f"{name}: stopped: {exc}", file=sys.stderr)
        return 3
    except TasksFailed as exc:
        print(f"{name}: failed: {exc}", file=sys.stderr)
        return 4
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{name}: terminated (SIGTERM)", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
