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
from pathlib import Path

import numpy as np

from experiments.allocator import keep_freed_memory
from experiments.progress import Progress
from experiments.tasks import ALL, BY_NAME, DESIGN, TASKS, Task
from solvers.numerics.initial_guess import HeadScheduleError
from solvers.numerics.ipopt import casadi_interrupted
from solvers.scenario_files import load_scenario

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


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def _add_field_options(parser: argparse.ArgumentParser, task: Task) -> None:
    """One option per field of the task's scenario, dragon and settings, from their specs.

    The default shown is the contest's value; the parsed default is None, so
    that an option the user did not give leaves a scenario file's value alone.
    """
    defaults = task.defaults()
    for name, spec in task.specs().items():
        flag = "--" + name.replace("_", "-")
        unit = f" in {spec['unit']}" if spec["unit"] else ""
        if spec["kind"] is bool:
            parser.add_argument(
                f"--no-{name.replace('_', '-')}",
                dest=name,
                action="store_false",
                default=None,
                help=f"skip: {spec['help']}",
            )
            continue
        parse = _integer if spec["kind"] is int else _number(spec["unit"] or "1")
        shown = f"{defaults[name]:g}"
        parser.add_argument(
            flag, type=parse, default=None, help=f"{spec['help']}{unit} (default {shown})"
        )
    parser.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="a TOML scenario file, or a qN.json to repeat its run; options given here "
        f"override it. Keys: {', '.join(task.specs())}",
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
    parser.add_argument("--version", action=_VersionAction)
    commands = parser.add_subparsers(dest="task", required=True, metavar="TASK")
    for task in (*TASKS, ALL, DESIGN):
        sub = commands.add_parser(task.name, help=task.help, description=task.description)
        _add_field_options(sub, task)
        _add_common(sub)
    animate = commands.add_parser(
        "animate",
        help="an animation (GIF; MP4 too if ffmpeg is installed) of q1, q2 or q4",
        description=(
            "Animates the coiling-in up to the termination moment (q1), its last minute "
            "(q2) or the turnaround from -100 s to 100 s (q4), the head marked, the time "
            "shown. Writes q1_coiling.gif, q2_termination.gif or q4_turnaround.gif."
        ),
    )
    _add_study(commands)
    view = commands.add_parser(
        "view",
        help="an interactive viewer of q1, q2 or q4: one self-contained HTML file",
        description=(
            "Writes q1_viewer.html, q2_viewer.html or q4_viewer.html: the benches as "
            "rectangles coloured by speed, a time slider with play/pause, a readout of every "
            "bench on hover; q2 marks the contact, q4 draws the S-curve. No network needed: "
            "the data and the script are inside the file."
        ),
    )
    view.add_argument("which", choices=["q1", "q2", "q4"], help="which motion to view")
    _add_common(view)
    animate.add_argument("which", choices=["q1", "q2", "q4"], help="which motion to animate")
    animate.add_argument(
        "--frames", type=int, default=80, help="number of frames, 2..2000 (default 80)"
    )
    animate.add_argument("--fps", type=int, default=12, help="frames per second (default 12)")
    _add_common(animate)
    return parser


def _add_study(commands) -> None:
    study = commands.add_parser(
        "study",
        help="one task over a grid of scenario fields: study.csv, study.json, study.png",
        description=(
            "Runs one task for every combination of the --vary values, each variant checked "
            "by the task's independent methods. A failing variant is recorded, not fatal; "
            "study.csv is rewritten after every row, so Ctrl-C keeps the rows done and the "
            "same command resumes. Any field of the task varies (bench-dragon TASK --help "
            "lists them, with '_' for '-')."
        ),
    )
    study.add_argument("which", choices=[task.name for task in TASKS], help="the task")
    study.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="FIELD=VALUES",
        help="a field and its values: a:b:step (inclusive) or v1,v2,...; repeat for a grid",
    )
    study.add_argument("--scenario", type=Path, metavar="FILE", help="the base scenario file")
    study.add_argument(
        "--workers", type=_integer, default=2, help="local worker processes (default 2)"
    )
    study.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a dask.distributed scheduler to run the rows on (pip install -e '.[cluster]')",
    )
    _add_common(study)


def _run_study(args: argparse.Namespace) -> None:
    from experiments import study

    task = BY_NAME[args.which]
    if not 1 <= args.workers <= 64:
        raise ValueError(f"workers must be an integer in [1, 64], got {args.workers}")
    base = load_scenario(args.scenario, task.specs()) if args.scenario else {}
    plan = study.plan_study(task.name, base, study.parse_vary(args.vary, task))
    stream = None if args.quiet else sys.stderr
    if args.scheduler is None:
        study.study(
            plan.task, plan.base, plan.grid, workers=args.workers, out=args.out, progress=stream
        )
        return
    try:
        from distributed import Client
    except ImportError:
        raise ValueError(
            "scheduler: dask.distributed is not installed; pip install -e '.[cluster]'"
        ) from None
    with Client(args.scheduler) as client:
        study.study(
            plan.task,
            plan.base,
            plan.grid,
            client.get_executor(),
            workers=args.workers,
            out=args.out,
            progress=stream,
        )


class _VersionAction(argparse.Action):
    """``--version``: the installed package's version, looked up only when it is asked for.

    ``importlib.metadata`` and the lookup take about 45 ms, paid by every run
    if the version were put into the parser as it is built (argparse's own
    ``version`` action takes the string).
    """

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(
            option_strings,
            dest,
            default=argparse.SUPPRESS,  # as argparse's own: no ``version`` in the namespace
            nargs=0,
            help="show the version and exit",
        )

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> None:
        print(f"bench-dragon {_version()}")  # on stdout, as argparse's own action prints it
        parser.exit()


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("bench-dragon")
    except metadata.PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


def resolve(task: Task, args: argparse.Namespace) -> tuple[object, object]:
    """The scenario and settings of a run: contest defaults, then the file, then the options.

    Raises
    ------
    ValueError
        For a bad file (its path and the key named) or a bad value (the option named).
    """
    values = load_scenario(args.scenario, task.specs()) if args.scenario else {}
    given = {name: getattr(args, name) for name in task.specs() if getattr(args, name) is not None}
    return task.resolve({**values, **given})


def _run_task(args: argparse.Namespace, progress: Progress) -> None:
    """Resolve the scenario, then import the task's script (only now: imports cost time), run it.

    The output directory is created only once the scenario is known to be valid.
    """
    if args.task == "study":
        _run_study(args)
        return
    if args.task == "view":
        from experiments import viewer

        settings = viewer.ViewerSettings(args.which)
        args.out.mkdir(exist_ok=True)
        viewer.run(settings, args.out, progress)
        return
    if args.task == "animate":
        from experiments import animate

        settings = animate.AnimationSettings(args.which, args.frames, args.fps)
        args.out.mkdir(exist_ok=True)
        animate.run(settings, args.out, progress)
        return
    task = BY_NAME[args.task]
    scenario, settings = resolve(task, args)
    module = importlib.import_module(task.module)
    if hasattr(module, "check"):  # the task's own cross-field checks, before anything is written
        module.check(scenario, settings)
    created = not args.out.exists()
    args.out.mkdir(exist_ok=True)
    try:
        module.run(scenario, settings, args.out, progress)
    except BaseException:
        if created and not any(args.out.iterdir()):
            args.out.rmdir()  # the run wrote nothing: leave no trace of it either
        raise


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bench-dragon`` console script."""
    keep_freed_memory()
    try:
        parser = build_parser()
    except KeyboardInterrupt:  # Ctrl-C while the modules load: nothing was written
        print("bench-dragon: interrupted; no file was written", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    progress = Progress(args.task, stream=None if args.quiet else sys.stderr)
    try:
        _run_task(args, progress)
    except (np.linalg.LinAlgError, HeadScheduleError) as error:  # ValueErrors, but solver failures
        print(f"bench-dragon {args.task}: failed: {error}", file=sys.stderr)
        return EXIT_FAILURE
    except (ValueError, OSError) as error:
        print(f"bench-dragon {args.task}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as error:  # a solver failure or a failed cross-check
        if casadi_interrupted(error):
            return _interrupted(args.task)
        print(f"bench-dragon {args.task}: failed: {error}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        return _interrupted(args.task)
    if not args.quiet:
        print(f"[{args.task}] done: files in {args.out}/", file=sys.stderr)
    return 0


def _interrupted(task: str) -> int:
    print(f"bench-dragon {task}: interrupted; no partial file was left", file=sys.stderr)
    return 130


if __name__ == "__main__":
    sys.exit(main())
