"""Command-line entry point ``taichi-flutter``.

Each subcommand lives in its own module under :mod:`taichi_flutter.commands`, which defines
``register(subparsers)``; the module adds its parser and sets ``func`` (called with the parsed args,
returns an exit code). Add a command by writing its module and naming it in ``COMMANDS``.
Every command that produces results takes ``--json PATH`` (keys documented in ``docs/cli.md``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from taichi_flutter.errors import RunInterrupted, UserError

COMMANDS = (
    "build",
    "static",
    "modal",
    "section-flutter",
    "section-lco",
    "fit-rf",
    "flutter",
    "run",
    "study",
    "sweep",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="taichi-flutter",
        description="Nonlinear flutter and post-flutter analysis of long-span cable-supported bridges.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"taichi_flutter.commands.{name.replace('-', '_')}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from taichi_flutter.model.validation import ModelError

    try:
        if getattr(args, "json", None):  # every command's --json: checked before it computes anything
            from taichi_flutter.io.output_guard import check_file_target

            check_file_target(args.json, "--json")
        return int(args.func(args) or 0)
    except (UserError, ModelError) as exc:
        print(f"taichi-flutter {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except RunInterrupted as exc:
        print(f"taichi-flutter {args.command}: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"taichi-flutter {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
