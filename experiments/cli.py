"""The ``bench-dragon`` command: one sub-command per contest task.

Errors a user can act on (a bad option value, an output directory that does not
exist) are printed as one line and exit with status 2, without a traceback;
nothing is written before all the numbers are computed and checked, and every
file is written atomically.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path

import numpy as np

from experiments import run_all
from experiments.progress import Progress
from solvers.numerics.initial_guess import HeadScheduleError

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


def _option(parser: argparse.ArgumentParser, flag: str, unit: str, default: float, what: str):
    """A numeric option whose help gives its meaning, unit and default."""
    unit_text = f" in {unit}" if unit != "1" else ""
    parser.add_argument(
        flag, type=_number(unit), default=default, help=f"{what}{unit_text} (default {default:g})"
    )


def _add_coiling_options(parser: argparse.ArgumentParser, pitch: bool = True) -> None:
    if pitch:
        _option(parser, "--pitch", "m", 0.55, "spiral pitch")
    _option(parser, "--head-speed", "m/s", 1.0, "speed of the head's front handle")
    _option(
        parser, "--start-turn", "turns", 16.0, "turn of the spiral on which the head starts, on +x"
    )


def _add_turnaround_options(parser: argparse.ArgumentParser) -> None:
    _option(parser, "--pitch", "m", 1.7, "pitch of the in-spiral")
    _option(parser, "--radius", "m", 4.5, "radius of the turnaround disc")
    _option(parser, "--ratio", "1", 2.0, "first arc's radius over the second's")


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
    q2 = tasks.add_parser(
        "q2",
        help="Task 2: the termination moment, when two benches first touch (result2.xlsx)",
        description=(
            "Task 2: the first moment (s) at which two non-adjacent benches touch while "
            "coiling in, found by a termination NLP (maximise t subject to the chain and "
            "a signed-distance non-overlap constraint) and certified by an exact rectangle "
            "test over the whole motion. Writes result2.xlsx, q2_table.md/.csv, q2.json, "
            "q2_contact.png, q2_gap.png and q2_pairs.png."
        ),
    )
    _add_coiling_options(q2)
    _add_common(q2)
    q3 = tasks.add_parser(
        "q3",
        help="Task 3: the smallest pitch that reaches the turnaround disc without collision",
        description=(
            "Task 3: the smallest spiral pitch (m) for which the head reaches the "
            "turnaround disc with no two benches touching at any moment of the approach. "
            "Sweeps the pitch (each certified by an exact rectangle test), solves a grazing "
            "NLP with the pitch as a variable, and confirms it by certificates at the answer "
            "+- 1e-6 m and by an independent bisection (--no-bisect skips it). Writes q3.json, "
            "q3_pitch_sweep.png, q3_contact.png and q3_approach.png."
        ),
    )
    _option(q3, "--radius", "m", 4.5, "radius of the turnaround disc")
    _add_coiling_options(q3, pitch=False)
    _option(q3, "--sweep-from", "m", 0.30, "smallest swept pitch")
    _option(q3, "--sweep-to", "m", 0.60, "largest swept pitch")
    _option(q3, "--sweep-step", "m", 0.01, "pitch step of the sweep")
    q3.add_argument(
        "--no-bisect",
        dest="bisect",
        action="store_false",
        help="skip the independent bisection of the pitch by the certificate alone (~20 s)",
    )
    q3.add_argument(
        "--n-benches", type=int, default=223, help="number of benches, >= 2 (default 223)"
    )
    _option(q3, "--head-length", "m", 3.41, "length of the head bench")
    _option(q3, "--body-length", "m", 2.20, "length of every body bench and of the tail")
    _option(q3, "--width", "m", 0.30, "width of every bench")
    _option(q3, "--hole-offset", "m", 0.275, "distance of each hole's centre from its bench end")
    _add_common(q3)
    q4 = tasks.add_parser(
        "q4",
        help="Task 4: the S-shaped turnaround, every handle from -100 s to 100 s (result4.xlsx)",
        description=(
            "Task 4: the dragon coils in, turns around inside the disc along two tangent "
            "circular arcs and coils out; positions (m) and speeds (m/s) of all handles "
            "every second from -100 s to 100 s (t = 0: the head enters the S-curve). Writes "
            "result4.xlsx, q4_table.md/.csv, q4.json, q4_path.png and q4_speeds.png."
        ),
    )
    _add_turnaround_options(q4)
    _option(q4, "--head-speed", "m/s", 1.0, "speed of the head's front handle")
    _add_common(q4)
    q5 = tasks.add_parser(
        "q5",
        help="Task 5: the largest head speed that keeps every handle at or below the limit",
        description=(
            "Task 5: along the Task 4 path, the largest constant head speed (m/s) for which "
            "no handle moves faster than --limit. The speeds scale with the head speed, so "
            "it is the limit over the largest speed ratio, found by a scan and an NLP over "
            "the head's position and cross-checked by an independent numpy search. Writes "
            "q5.json and q5_speeds.png."
        ),
    )
    _option(q5, "--limit", "m/s", 2.0, "largest allowed speed of any handle")
    _add_turnaround_options(q5)
    _add_common(q5)
    everything = tasks.add_parser(
        "all",
        help="every task with the contest's values, and summary.md",
        description=(
            "Runs Tasks 1-5 with the contest's values into --out and writes summary.md "
            "(the answers, the 7-handle tables, links to every file and figure)."
        ),
    )
    _add_common(everything)
    animate = tasks.add_parser(
        "animate",
        help="an animation (GIF; MP4 too if ffmpeg is installed) of q1, q2 or q4",
        description=(
            "Animates the coiling-in up to the termination moment (q1), its last minute "
            "(q2) or the turnaround from -100 s to 100 s (q4), the head marked, the time "
            "shown. Writes q1_coiling.gif, q2_termination.gif or q4_turnaround.gif."
        ),
    )
    animate.add_argument("which", choices=["q1", "q2", "q4"], help="which motion to animate")
    animate.add_argument(
        "--frames", type=int, default=80, help="number of frames, 2..2000 (default 80)"
    )
    animate.add_argument("--fps", type=int, default=12, help="frames per second (default 12)")
    _add_common(animate)
    return parser


TASKS: dict[str, tuple[str, str]] = {
    **{name: (module, settings) for name, module, settings, _ in run_all.TASKS},
    "all": ("experiments.run_all", "AllSettings"),
    "animate": ("experiments.animate", "AnimationSettings"),
}
"""Sub-command -> (module with ``run(settings, out, progress)``, its settings class)."""


def _run_task(args: argparse.Namespace, progress: Progress) -> None:
    """Import the task's script (only then: imports cost time) and run it.

    The settings dataclass's fields have the options' names (``--head-speed``
    -> ``head_speed``), so the settings are read off the parsed arguments.
    """
    module_name, settings_name = TASKS[args.task]
    module = importlib.import_module(module_name)
    settings_class = getattr(module, settings_name)
    settings = settings_class(**{f.name: getattr(args, f.name) for f in fields(settings_class)})
    module.run(settings, args.out, progress)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bench-dragon`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    progress = Progress(args.task, stream=None if args.quiet else sys.stderr)
    try:
        args.out.mkdir(exist_ok=True)
        _run_task(args, progress)
    except (np.linalg.LinAlgError, HeadScheduleError) as error:  # ValueErrors, but solver failures
        print(f"bench-dragon {args.task}: failed: {error}", file=sys.stderr)
        return EXIT_FAILURE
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
