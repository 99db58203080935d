"""``khepera record-teacher OUTDIR``: the paper's demonstration set from the
scripted teachers on the simulated robot.

Records, in virtual time, skill 1 (load) seven times, skill 2 (corridor)
for about 8.7 minutes, skill 3 (unload) nine times and one full-task run
for training, three full-task validation runs and ten full-task test runs
(see :mod:`khepera.app.dataset` and docs/teacher.md), then prints how many runs
and minutes of each were recorded beside the paper's minutes.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from khepera.app.commands._args import non_negative, non_negative_int, seed
from khepera.app.commands._task import add_task_argument, chosen_task
from khepera.errors import ConfigError

if TYPE_CHECKING:
    from khepera.app.options import Subparsers
    from khepera.app.tasks import Task


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "record-teacher",
        help="record the paper's demonstration set from the scripted teachers",
        description=(
            "Record the demonstration set of the paper's section V on the simulated "
            "robot (sim://, ltu arena, virtual time, 10 Hz): load 7 times (~2.6 min), "
            "corridor ~8.7 min, unload 9 times (~4.6 min), one full-task training run, "
            "3 validation and 10 test runs of the full task, each marked with the "
            "teacher's skills; or another task's set (--task). Every run's arena, "
            "start and timing derive from --seed."
        ),
    )
    parser.add_argument(
        "outdir", metavar="OUTDIR", help="directory to write (must be empty or new)"
    )
    parser.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="dataset seed; every run's seed derives from it (default 0)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a small set of short runs (for tests and a first look)",
    )
    parser.add_argument(
        "--test-runs",
        type=non_negative_int,
        default=None,
        metavar="N",
        help="record N whole-task test runs instead of the recipe's (the full "
        "set's 10, --quick's fewer; 0: a set to train on only, like the one "
        "bench control records); recorded in the manifest's recipe",
    )
    parser.add_argument(
        "--noise",
        type=non_negative,
        default=1.0,
        help="the simulator's sensor-noise scale (1 = its default, 0 = none, "
        "3 = three times it); recorded in the manifest",
    )
    parser.add_argument(
        "--style",
        default="steady",
        help="the kind of person the teacher plays: steady (default) or "
        "casual (turns either way round, waits of any length, a slow "
        "speed level in some runs, occasional corrections); recorded in "
        "the manifest",
    )
    parser.add_argument(
        "--arena",
        default=None,
        help="built-in arena or arena file (default the task's; the teacher "
        "expects its task's layout); recorded in the manifest",
    )
    add_task_argument(parser)
    parser.add_argument(
        "--force",
        action="store_true",
        help="record into a non-empty OUTDIR, replacing a previous dataset's "
        "recordings and manifest there (other files are left alone)",
    )
    parser.set_defaults(func=run)


def _check_outdir(outdir: Path, force: bool) -> None:
    if outdir.exists() and not outdir.is_dir():
        raise ConfigError(f"output directory {outdir} is a file, not a directory.")
    if outdir.is_dir() and any(outdir.iterdir()) and not force:
        raise ConfigError(
            f"output directory {outdir} is not empty; choose a new or empty "
            f"directory, or pass --force to replace a dataset recorded there."
        )


def run(args: argparse.Namespace) -> int:
    from khepera.app.dataset import check_style, clear_dataset

    task = chosen_task(args)
    outdir = Path(args.outdir)
    check_style(args.style)
    _check_outdir(outdir, args.force)
    if args.force and outdir.is_dir():
        clear_dataset(outdir)
    began = time.perf_counter()
    manifest = _record(args, task, outdir)
    wall = time.perf_counter() - began
    _print_summary(args, task, outdir, manifest, wall)
    return 0


def _record(args: argparse.Namespace, task: Task, outdir: Path) -> dict:
    """Record the set with a progress bar on stderr; returns the manifest."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from khepera.app.dataset import record_dataset

    recipe = task.quick if args.quick else task.recipe
    if args.test_runs is not None:
        recipe = dataclasses.replace(recipe, test_runs=args.test_runs)  # type: ignore[type-var]
    with Progress(
        TextColumn("[bold]recording[/bold] {task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.1f} min"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        bar_task = bar.add_task("", total=recipe.expected_minutes())

        def progress(done: float, total: float, label: str) -> None:
            bar.update(bar_task, completed=done, total=total, description=label)

        return record_dataset(
            outdir,
            args.seed,
            progress=progress,
            recipe=recipe,
            overwrite=args.force,
            noise=args.noise,
            arena=args.arena,
            style=args.style,
            task=task,
        )


def _print_summary(
    args: argparse.Namespace, task: Task, outdir: Path, manifest: dict, wall: float
) -> None:
    """The table of runs and minutes per set, beside the source's minutes."""
    from rich.console import Console
    from rich.table import Table

    reference = task.reference_minutes or {}
    paper = {f"train/{name}": minutes for name, minutes in reference.items()}
    arena = args.arena if args.arena is not None and args.arena != task.arena else None
    table = Table(
        title=f"Demonstrations in {outdir} (seed {args.seed}, noise {args.noise:g}"
        f"{', task ' + task.name if task.name != 'ltu' else ''}"
        f"{', arena ' + arena if arena else ''}"
        f"{', style ' + args.style if args.style != 'steady' else ''}"
        f"{', quick' if args.quick else ''})"
    )
    columns: tuple[tuple[str, Literal["left", "right"]], ...] = (
        ("set", "left"),
        ("runs", "right"),
        ("minutes", "right"),
        ("paper minutes", "right"),
    )
    for name, justify in columns:
        table.add_column(name, justify=justify)
    for key, runs in manifest["counts"].items():
        minutes = manifest["minutes"][key]
        table.add_row(
            key, str(runs), f"{minutes:.2f}", f"{paper[key]:.1f}" if key in paper else "-"
        )
    out = Console(file=sys.stdout)
    out.print(table)
    total = sum(manifest["minutes"].values())
    out.print(
        f"{sum(manifest['counts'].values())} recordings, {total:.1f} min of "
        f"demonstration in {wall:.1f} s of wall time; manifest {outdir / 'manifest.json'}"
        + (f"; {manifest['timeouts']} phase time-outs" if manifest["timeouts"] else "")
    )
