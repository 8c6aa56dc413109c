"""dualgait: estimate how a person walks, in 3-D, from one camera.

Stages, in data-flow order: motions -> render -> fit -> track -> Blender add-on.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import PackageNotFoundError, version

from dualgait.render.errors import DualgaitInputError


def _version() -> str:
    try:
        return version("dualgait")
    except PackageNotFoundError:
        return "unknown"


def _get_parser() -> argparse.ArgumentParser:
    from dualgait.cli import addon as addon_cli
    from dualgait.cli import data as data_cli
    from dualgait.cli import demo
    from dualgait.cli import evaluate as evaluate_cli
    from dualgait.cli import fit as fit_cli
    from dualgait.cli import lowerbound as lowerbound_cli
    from dualgait.cli import motions as motions_cli
    from dualgait.cli import people as people_cli
    from dualgait.cli import render as render_cli
    from dualgait.cli import track as track_cli

    parser = argparse.ArgumentParser(prog="dualgait", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-V", "--version", action="version", version=f"dualgait {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    data_cli.add_parser(sub)
    motions_cli.add_parser(sub)
    render_cli.add_parser(sub)
    fit_cli.add_parser(sub)
    lowerbound_cli.add_parser(sub)
    people_cli.add_parser(sub)
    track_cli.add_parser(sub)
    evaluate_cli.add_parser(sub)
    demo.add_parser(sub)
    addon_cli.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``dualgait`` command; bad input gives one line on stderr and status 2."""
    args = _get_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (DualgaitInputError, ValueError) as err:  # library errors name the file or the parameter
        print(f"dualgait: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dualgait: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
