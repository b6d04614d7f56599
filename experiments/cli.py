"""The ``bench-dragon`` command: one sub-command per contest task.

Errors a user can act on (a bad option value, an output directory that does not
exist) are printed as one line and exit with status 2, without a traceback;
nothing is written before all the numbers are computed and checked, and every
file is written atomically.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from experiments.progress import Progress

EXIT_USAGE = 2
EXIT_FAILURE = 1


def _number(kind: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number ({kind}), got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number ({kind}), got {text!r}")
        return value

    return parse


def _output_directory(text: str) -> Path:
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} exists and is not a directory")
    if not path.exists() and not path.parent.is_dir():
        raise argparse.ArgumentTypeError(
            f"the parent directory of {text!r} does not exist; create it first"
        )
    return path


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=_output_directory,
        default=Path("results"),
        help="output directory, created if its parent exists (default: results)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def _add_coiling_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--pitch", type=_number("m"), default=0.55, help="spiral pitch in m (default 0.55)"
    )
    parser.add_argument(
        "--head-speed",
        type=_number("m/s"),
        default=1.0,
        help="speed of the head's front handle in m/s (default 1)",
    )
    parser.add_argument(
        "--start-turn",
        type=_number("turns"),
        default=16.0,
        help="turn of the spiral on which the head starts, on the +x axis (default 16)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``bench-dragon`` with all its sub-commands."""
    parser = argparse.ArgumentParser(
        prog="bench-dragon",
        description=(
            "The bench dragon of the modelling contest as one CasADi/Ipopt model. "
            "Each sub-command solves one task, checks every number against an "
            "independent method, and writes its files into --out."
        ),
    )
    tasks = parser.add_subparsers(dest="task", required=True, metavar="TASK")
    q1 = tasks.add_parser(
        "q1",
        help="Task 1: every handle's position and speed while coiling in (result1.xlsx)",
        description=(
            "Task 1: positions (m) and speeds (m/s) of all 224 handles at every time "
            "step while the head coils in clockwise along the spiral. Writes "
            "result1.xlsx, q1_table.md/.csv, q1.json and q1_dragon.png."
        ),
    )
    _add_coiling_options(q1)
    q1.add_argument(
        "--t-end", type=_number("s"), default=300.0, help="last time in s (default 300)"
    )
    q1.add_argument("--step", type=_number("s"), default=1.0, help="time step in s (default 1)")
    _add_common(q1)
    return parser


def _run_q1(args: argparse.Namespace, progress: Progress) -> None:
    from experiments.q1_coiling import CoilingSettings, run

    settings = CoilingSettings(
        pitch=args.pitch,
        head_speed=args.head_speed,
        start_turn=args.start_turn,
        t_end=args.t_end,
        step=args.step,
    )
    run(settings, args.out, progress)


TASKS: dict[str, Callable[[argparse.Namespace, Progress], None]] = {"q1": _run_q1}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bench-dragon`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    progress = Progress(args.task, stream=None if args.quiet else sys.stderr)
    try:
        args.out.mkdir(exist_ok=True)
        TASKS[args.task](args, progress)
    except (ValueError, OSError) as error:
        print(f"bench-dragon {args.task}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as error:  # a solver failure or a failed cross-check
        print(f"bench-dragon {args.task}: failed: {error}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"bench-dragon {args.task}: interrupted; no partial file was left", file=sys.stderr)
        return 130
    if not args.quiet:
        print(f"[{args.task}] done: files in {args.out}/", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
