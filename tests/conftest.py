"""Shared test settings and fixtures.

Hypothesis runs a bounded number of examples with no deadline: these machines
are shared and noisy, and no test here asserts on time.

The suite runs in several worker processes (pytest-xdist, ``-n`` in
pyproject.toml). What is costly to make and only read by the tests (the
teacher's quick demonstration set, the model trained on it) is made once per
run in a folder every worker sees, under a lock, and then read by every
module that needs it.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import os
import pickle
import shutil
import sys
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import pytest
from hypothesis import HealthCheck, settings

# Bytecode is cached for the test run even where PYTHONDONTWRITEBYTECODE is
# set (a sandbox setting; __pycache__ is in .gitignore): every worker
# collects every test module, and without a cache each one rewrites the
# test modules' asserts and compiles them and the packages again, about
# 6 s of CPU per worker on every run (`pytest --collect-only -n 0`: 10.3 s
# uncached, 3.8 s cached). What a subprocess test starts reads the cache
# too. Set here, before any test module is collected.
sys.dont_write_bytecode = False

#: Hypothesis profiles, chosen with ``HYPOTHESIS_PROFILE`` (default: "dev",
#: what the README's test command runs). A property test names its example
#: count for the "ci" profile (``examples(n)``); "dev" runs a quarter of it,
#: at least 20 (or all n when fewer), "thorough" ten times it:
#: ``HYPOTHESIS_PROFILE=ci python -m pytest -q`` runs every count as written.
EXAMPLE_SCALE = {"dev": 0.25, "ci": 1.0, "thorough": 10.0}
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "dev")
if PROFILE not in EXAMPLE_SCALE:
    raise pytest.UsageError(
        f"HYPOTHESIS_PROFILE={PROFILE!r} is not a profile of this suite: "
        f"one of {', '.join(EXAMPLE_SCALE)}."
    )
for _name, _scale in EXAMPLE_SCALE.items():
    settings.register_profile(
        _name,
        max_examples=max(20, round(100 * _scale)),  # a test that names no count
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
settings.load_profile(PROFILE)


def examples(n: int) -> int:
    """The example count of a property test that runs ``n`` in the "ci"
    profile, scaled to the profile in force (:data:`EXAMPLE_SCALE`)."""
    return max(min(n, 20), round(n * EXAMPLE_SCALE[PROFILE]))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto``: one worker more than the cores this process may use, so
    the cores keep busy while a worker waits on a terminal, a pty or a
    subprocess (a good part of the suite's wall time)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return cores + 1


def pytest_collection_modifyitems(config, items) -> None:
    """The unit of work of the parallel run (``--dist loadgroup``): a test
    module, all its tests in one worker so its module fixtures are made once,
    unless the module says ``SPREAD_OVER_WORKERS = True`` (its costly fixtures
    are shared, :func:`shared_artifact`): then each of its tests goes to
    whichever worker is free. xdist hands out the modules with the most tests
    first and the single tests last, to fill the gaps."""
    for item in items:
        module = getattr(item, "module", None)  # a doctest has none: spread
        if module is not None and not getattr(module, "SPREAD_OVER_WORKERS", False):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


#: The teacher's set the recognition tests share: the quick recipe, seed 5.
TEACHER_SET_SEED = 5


@contextmanager
def _locked(path: Path):
    """Hold an exclusive lock on ``path`` (a lock file) while inside."""
    try:
        import fcntl
    except ImportError:  # no flock: each worker builds into its own folder anyway
        yield
        return
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def shared_artifact(tmp_path_factory) -> Callable[[str, Callable[[Path], None]], Path]:
    """``shared_artifact(name, build)``: the folder ``name``, filled by
    ``build(folder)`` once per test run, whichever worker asks first; the
    others wait for it and get the same folder. Tests only read it."""
    base = tmp_path_factory.getbasetemp()
    # Under xdist each worker's base is a child of the run's own folder.
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    root = root / "shared"
    root.mkdir(exist_ok=True)

    def get(name: str, build: Callable[[Path], None]) -> Path:
        folder = root / name
        with _locked(root / f"{name}.lock"):
            if not (root / f"{name}.done").exists():
                if folder.exists():  # a build that failed part-way
                    shutil.rmtree(folder)
                folder.mkdir()
                build(folder)
                (root / f"{name}.done").touch()
        return folder

    return get


@pytest.fixture
def smallest_quick_set(monkeypatch):
    """``--quick`` of the ltu task records, for this test, the smallest set
    that still trains every recognizer and chooses the thresholds: its quick
    recipe with one run of each kind and a 12 s corridor. For end-to-end
    tests of a command's path (demo, bench recognition), not of the set."""
    import dataclasses
    from types import MappingProxyType

    from khepera.app.tasks import registry

    ltu = registry.TASKS["ltu"]
    smallest = dataclasses.replace(
        ltu.quick, load_runs=1, corridor_minutes=0.2, unload_runs=1, test_runs=1
    )
    tasks = {**registry.TASKS, "ltu": dataclasses.replace(ltu, quick=smallest)}
    monkeypatch.setattr(registry, "TASKS", MappingProxyType(tasks))
    return smallest


class TeacherSet(NamedTuple):
    """A recorded demonstration set: its folder, the manifest that
    ``record_dataset`` returned, and the progress calls it made."""

    path: Path
    manifest: dict
    progress: list


@pytest.fixture(scope="session")
def teacher_set(shared_artifact) -> TeacherSet:
    """The quick recipe (:data:`khepera.app.dataset.QUICK`) of seed
    :data:`TEACHER_SET_SEED`, recorded once per run."""
    from khepera.app.dataset import QUICK, record_dataset

    def build(folder: Path) -> None:
        calls = []
        manifest = record_dataset(
            folder / "set",
            seed=TEACHER_SET_SEED,
            recipe=QUICK,
            progress=lambda done, total, label: calls.append((done, total, label)),
        )
        # Pickled, not JSON: the tests see exactly what was returned.
        (folder / "returned.pickle").write_bytes(pickle.dumps((manifest, calls)))

    folder = shared_artifact("teacher-set", build)
    manifest, calls = pickle.loads((folder / "returned.pickle").read_bytes())
    return TeacherSet(folder / "set", manifest, calls)


@pytest.fixture(scope="session")
def teacher_model(shared_artifact, teacher_set) -> Path:
    """The model ``khepera train`` makes of :func:`teacher_set` with every
    default (every recognizer, thresholds chosen, the control libraries)."""
    return shared_artifact("teacher-model", _train_teacher_model(teacher_set)) / "model.json.gz"


@pytest.fixture(scope="session")
def teacher_model_output(shared_artifact, teacher_set, teacher_model) -> str:
    """What that ``khepera train`` printed on stdout."""
    folder = shared_artifact("teacher-model", _train_teacher_model(teacher_set))
    return (folder / "stdout.txt").read_text()


def _train_teacher_model(teacher_set: TeacherSet) -> Callable[[Path], None]:
    def build(folder: Path) -> None:
        from khepera.app.cli import main

        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = main(["train", str(teacher_set.path), "-o", str(folder / "model.json.gz")])
        (folder / "stdout.txt").write_text(out.getvalue())
        assert code == 0, out.getvalue()

    return build


class ControlModel(NamedTuple):
    """A model ``bench control``'s ``train`` made, saved: its file and the
    seed of every run it was trained on."""

    path: Path
    seeds: frozenset


#: The demonstration set of :func:`control_model`: dataset seed 0, the
#: recorded thresholds (100, 190), load 7, corridor 4 min, unload 9, one
#: task and one validation run. tests/test_control.py's floors were measured
#: on it.
CONTROL_MODEL_SEED = 0


@pytest.fixture(scope="session")
def control_model(shared_artifact) -> ControlModel:
    """The model the control tests drive (tests/test_control.py,
    tests/test_control_ablation.py), trained once per run."""

    def build(folder: Path) -> None:
        from khepera.app.bench.control import train
        from khepera.app.dataset import Recipe

        recipe = Recipe(
            load_runs=7,
            corridor_minutes=4.0,
            unload_runs=9,
            task_runs=1,
            validation_runs=1,
            test_runs=0,
        )
        model, seeds = train(CONTROL_MODEL_SEED, thresholds=(100, 190), recipe=recipe)
        model.save(folder / "model.json.gz")
        (folder / "seeds.pickle").write_bytes(pickle.dumps(frozenset(seeds)))

    folder = shared_artifact("control-model", build)
    return ControlModel(
        folder / "model.json.gz", pickle.loads((folder / "seeds.pickle").read_bytes())
    )


class ControlBench(NamedTuple):
    """bench control's model of a small demonstration set and its benchmark:
    the dataset seed, the recipe, the model, the seeds of every training
    run, the test seeds and ``benchmark``'s result there; and what the
    training made on the way (:func:`reuse_control_training`): the
    recorded set's folder and manifest, and ``train_on``'s models (pickled)
    by what it was told (:func:`_training_key`), of the first
    demonstration of each skill and of all."""

    seed: int
    recipe: object
    model: object
    training_seeds: set
    test_seeds: list
    result: dict
    recorded: Path
    manifest: dict
    trained: dict


#: Dataset seed and test seed of :func:`small_control_bench`.
CONTROL_SET_SEED, CONTROL_TEST_SEED = 23, 300

#: bench control's budget factor (``BUDGET_FACTOR``, 3: a run may take three
#: times the teacher's stages) in :func:`small_control_bench` and the tests
#: that compare with it (:func:`reuse_control_training`): they assert that
#: two paths give the same runs, not how well the model drives, and a run
#: that fails takes its whole budget (seed 300's whole task: 806 teacher
#: stages, so 2418 at 3 and 806 here).
SHORT_BUDGET_FACTOR = 1.0


def _short_budgets(patch: pytest.MonkeyPatch) -> None:
    """bench control's budgets at :data:`SHORT_BUDGET_FACTOR` while ``patch`` is active."""
    import importlib

    # runs computes the budgets; summary and ablation write the factor into
    # their results. (The package's ``ablation`` is also a function's name.)
    for name in ("runs", "summary", "ablation"):
        module = importlib.import_module(f"khepera.app.bench.control.{name}")
        patch.setattr(module, "BUDGET_FACTOR", SHORT_BUDGET_FACTOR)


def _training_key(train_on, args, kwargs) -> tuple:
    """What a call of bench control's ``train_on`` is told: its
    demonstrations and validation runs by file name (per skill, in order),
    the seed, the thresholds and the methods (not ``say``)."""
    bound = inspect.signature(train_on).bind(*args, **kwargs)
    bound.apply_defaults()
    call = bound.arguments
    return (
        tuple(
            (skill, tuple(Path(r.path).name for r in runs)) for skill, runs in call["demos"].items()
        ),
        tuple(Path(r.path).name for r in call["validation"]),
        call["seed"],
        call["thresholds"],
        tuple(call["methods"]),
    )


@pytest.fixture(scope="session")
def small_control_bench(shared_artifact) -> ControlBench:
    """``train`` (bench control's) on the smallest set that trains a whole
    controller -- the quick recipe without test runs -- of dataset seed
    :data:`CONTROL_SET_SEED`, and ``benchmark`` of teacher, flat and gated
    on the whole task on test seed :data:`CONTROL_TEST_SEED` (budgets at
    :data:`SHORT_BUDGET_FACTOR`): made once per
    run, for the tests that compare ``learn --lessons`` and ``bench control
    --curve`` with it. The set is recorded once and the models of its
    first demonstration of each skill and of all of it are trained
    (``train_curve``, as ``--curve 1,all``), both kept for the curve tests
    (:func:`reuse_control_training`)."""
    import dataclasses

    from khepera.app import dataset
    from khepera.app.bench.control import benchmark, runs, train_curve

    recipe = dataclasses.replace(dataset.QUICK, test_runs=0)
    tests = [CONTROL_TEST_SEED]

    def build(folder: Path) -> None:
        record, train_on = dataset.record_dataset, runs.train_on
        made: dict = {}
        trained: dict = {}

        def recording(outdir, *args, **kwargs):
            made["manifest"] = manifest = record(outdir, *args, **kwargs)
            shutil.copytree(outdir, folder / "set")
            return manifest

        def training(*args, **kwargs):
            model = train_on(*args, **kwargs)
            trained[_training_key(train_on, args, kwargs)] = pickle.dumps(model)
            return model

        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(dataset, "record_dataset", recording)
            patch.setattr(runs, "train_on", training)
            (_, model), seeds = train_curve(CONTROL_SET_SEED, (1, None), recipe=recipe)
        with pytest.MonkeyPatch.context() as patch:
            _short_budgets(patch)
            result = benchmark(tests, ("teacher", "flat", "gated"), ("task",), model, seeds)
        made_now = (model, seeds, result, made["manifest"], trained)
        (folder / "made.pickle").write_bytes(pickle.dumps(made_now))

    folder = shared_artifact("small-control-bench", build)
    model, seeds, result, manifest, trained = pickle.loads((folder / "made.pickle").read_bytes())
    return ControlBench(
        CONTROL_SET_SEED, recipe, model, seeds, tests, result, folder / "set", manifest, trained
    )


@pytest.fixture
def reuse_control_training(monkeypatch, small_control_bench) -> ControlBench:
    """For this test, bench control's training of :func:`small_control_bench`'s
    set reuses what that fixture made: recording the set (same seed, recipe,
    noise, style, arena and task, however passed) copies its recordings, and ``train_on`` of the
    same demonstrations and validation runs (by file name) and options
    returns a copy of its model. Any other call runs as it is. bench
    control's budgets are that fixture's (:data:`SHORT_BUDGET_FACTOR`)."""
    from khepera.app import dataset
    from khepera.app.bench.control import runs

    small = small_control_bench
    record, train_on = dataset.record_dataset, runs.train_on
    same_set = dict(seed=small.seed, recipe=small.recipe, noise=1.0, style="steady", arena=None)

    def recording(*args, **kwargs):
        # The task by name or as the Task; progress and overwrite change no recording.
        bound = inspect.signature(record).bind(*args, **kwargs)
        bound.apply_defaults()
        call = bound.arguments
        task = call["task"]
        task = runs.get_task(task) if isinstance(task, str) else task
        if {k: call[k] for k in same_set} == same_set and task == runs.get_task("ltu"):
            shutil.copytree(small.recorded, call["outdir"], dirs_exist_ok=True)
            return pickle.loads(pickle.dumps(small.manifest))
        return record(*args, **kwargs)

    def training(*args, **kwargs):
        model = small.trained.get(_training_key(train_on, args, kwargs))
        return train_on(*args, **kwargs) if model is None else pickle.loads(model)

    monkeypatch.setattr(dataset, "record_dataset", recording)
    monkeypatch.setattr(runs, "train_on", training)
    _short_budgets(monkeypatch)
    return small
