"""``khepera bench control``: does PSL do the task? Success judged from the
simulator's ground truth, in virtual time.

Training: the paper's demonstration set recorded by the scripted teacher
from one dataset seed (``--train-seed``, as ``khepera record-teacher``
does, with three validation runs for the Bayes filter's parameters and no
test runs), and a model trained on it (PSLH, PSLE, Bayes filter). Testing:
for every test seed (``--seeds``, disjoint from every training run's seed:
checked) and scenario, the scripted teacher first does the scenario on the
simulated robot ``sim://?arena=ltu&seed=S`` (its duration sets the budget,
3x), then each controller starts from exactly the teacher's start (the
teacher's hands place the robot; for ``unload`` also the cylinder on it).

What counts as success (``judge`` below, all from ground truth):

* ``load``: the cylinder gets loaded (the person's hands lift it onto the
  robot, which they do only when it stops in front of it at the loading
  end) within the budget.
* ``corridor_down`` / ``corridor_up``: the robot's centre reaches the end of
  the teacher's own pass (projected on the pass's centre line, within 5 mm
  of its end, and less than 90 mm from the line) within the budget.
* ``unload``: the hands place the cylinder inside the arena's unload region
  (they do only when the robot stops carrying in the unloading corner),
  and at the end of the run the cylinder is 70-160 mm from where they
  placed it (pushed "about 10 cm"). The run ends early once it has moved
  70 mm and the robot's rim is 20 mm clear of it (the push is over).
* ``task``: loaded, then unloaded and pushed as for ``unload``, within the
  budget.

The gated controller starts each scenario in the scenario's phase of the
whole task (:func:`start_phase`; the task at its beginning).

A run ends at success, at the budget, or when the robot has not moved
(10 mm, 0.1 rad) for :data:`GIVE_UP_S` seconds. Also counted per run: wall
contacts (stages where the robot's rim comes within 0.5 mm of a wall, counted
once per touch), stuck episodes (:data:`STUCK_S` seconds without moving,
counted once per episode), fallbacks per stage (the controller's), and the
time to completion (virtual seconds).

``--without RULE[,RULE]`` switches controller rules off (docs/control.md);
``--ablation`` runs everything with all rules on and then with each rule off
in turn (:func:`ablation`); ``--jobs N`` runs the units (one scenario in the
world of one test seed) in N worker processes, collected in the units'
order, so the results do not depend on N. ``--noise X`` scales the
simulator's sensor noise in the training demonstrations and the test runs
(``--test-noise`` in the test runs only), ``--style`` chooses the person the
scripted teacher plays, ``--curve N,N,...`` trains one model per amount of
demonstrations and benchmarks each; all combine with ``--jobs``. The judge
is :mod:`khepera.app.bench.judge`.
"""

from __future__ import annotations

import json
import math
import random
import statistics
import sys
import tempfile
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

from khepera.app.bench.judge import (  # noqa: F401
    CONTACT_MM,
    GIVE_UP_S,
    PUSH_MAX_MM,
    PUSH_MIN_MM,
    STUCK_S,
    Judge,
    region_skill,
)
from khepera.errors import ConfigError

if TYPE_CHECKING:
    import argparse

    from fakes.simulator import Simulator
    from khepera.app.dataset import Recipe
    from khepera.app.options import Subparsers
    from khepera.app.recognition import RecognitionModel
    from khepera.stream import Controller

SCENARIOS = ("load", "corridor_up", "corridor_down", "unload", "task")
CONTROLLERS = ("teacher", "flat", "per_skill", "gated", "gated_oracle")
RATE_HZ = 10.0
BUDGET_FACTOR = 3.0

_SKILL_OF = {
    "load": "load",
    "corridor_up": "corridor",
    "corridor_down": "corridor",
    "unload": "unload",
    "task": None,
}


def register(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "control",
        help="task success of PSL controllers on the simulated robot",
        description="Success of the scripted teacher, flat PSL, each skill's library, the "
        "recognizer-gated controller and the oracle-gated one, judged from the "
        "simulator's ground truth in virtual time.",
    )
    from khepera.app.commands._args import seed as seed_type

    parser.add_argument(
        "--seeds",
        type=seed_range,
        default=range(100, 103),
        help="test seeds A-B (inclusive; default 100-102)",
    )
    parser.add_argument(
        "--train-seed",
        type=seed_type,
        default=0,
        help="dataset seed of the training demonstrations (default 0)",
    )
    parser.add_argument(
        "--model",
        default=None,
        help="use this trained model instead of recording and training one "
        "(it must come from a dataset whose seeds do not overlap)",
    )
    parser.add_argument(
        "--save-model", default=None, metavar="FILE", help="save the model trained here"
    )
    parser.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help=f"comma-separated subset of {','.join(CONTROLLERS)}",
    )
    parser.add_argument(
        "--scenarios",
        default=",".join(SCENARIOS),
        help=f"comma-separated subset of {','.join(SCENARIOS)}",
    )
    parser.add_argument(
        "--without",
        default=None,
        metavar="RULE[,RULE]",
        help="switch these controller rules off (docs/control.md names them)",
    )
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="run with every rule on, then with each rule off in turn, and "
        "print the successes side by side",
    )
    from khepera.app.commands._args import positive_int

    parser.add_argument(
        "--jobs",
        type=positive_int,
        default=1,
        help="run the test seeds in this many processes (default 1; the "
        "results do not depend on it)",
    )
    from khepera.app.commands._args import non_negative

    parser.add_argument(
        "--noise",
        type=non_negative,
        default=1.0,
        help="the simulator's sensor-noise scale for the training "
        "demonstrations and the test runs (1 = its default)",
    )
    parser.add_argument(
        "--test-noise",
        type=non_negative,
        default=None,
        metavar="X",
        help="the sensor-noise scale of the test runs only (default: --noise)",
    )
    parser.add_argument(
        "--style",
        default="steady",
        help="the kind of person the scripted teacher plays, in training and "
        "in the test runs' teacher: steady (default) or casual",
    )
    parser.add_argument(
        "--curve",
        default=None,
        metavar="N,N,...",
        help="a learning curve: train on the first N demonstrations of each "
        "skill (and at most N whole-task runs) of the recorded set, for "
        "each N (or 'all'), and benchmark each model: one row per amount",
    )
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.set_defaults(func=run)


def seed_range(text: str) -> range:
    """``A-B`` (inclusive) or a single seed."""
    import argparse

    parts = text.split("-")
    try:
        if len(parts) == 1:
            a = b = int(parts[0])
        elif len(parts) == 2:
            a, b = int(parts[0]), int(parts[1])
        else:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a seed range like 100-109") from None
    if a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"{text!r}: a range A-B needs 0 <= A <= B")
    return range(a, b + 1)


def _subset(text: str, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    chosen = tuple(s.strip() for s in text.split(",") if s.strip())
    for name in chosen:
        if name not in known:
            raise ConfigError(f"--{what}: unknown {name!r}; choose from {', '.join(known)}.")
    return chosen


# --- training --------------------------------------------------------------------


def parse_curve(text: str) -> list[int | None]:
    """``1,2,4,all``: amounts of demonstrations per skill (None: all)."""
    amounts: list[int | None] = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        if part == "all":
            amounts.append(None)
            continue
        try:
            amount = int(part)
        except ValueError:
            amount = 0
        if amount < 1:
            raise ConfigError(f"--curve: {part!r} is not a number of demonstrations >= 1 or 'all'.")
        amounts.append(amount)
    if not amounts:
        raise ConfigError("--curve needs at least one amount, e.g. 1,2,4,all.")
    return amounts


def first_demonstrations(demos: dict, per_skill: int | None) -> dict:
    """The first ``per_skill`` recordings of each skill and of the
    whole-task runs (None: all), in the recorded order."""
    if per_skill is None:
        return {key: list(runs) for key, runs in demos.items()}
    return {key: list(runs)[:per_skill] for key, runs in demos.items()}


def train(
    seed: int,
    say: Callable[[str], None] = lambda m: None,
    thresholds: str | tuple[int, int] = "auto",
    recipe: Recipe | None = None,
    *,
    noise: float = 1.0,
    style: str = "steady",
    per_skill: Sequence[int | None] = (None,),
) -> tuple[RecognitionModel | list[RecognitionModel], set[int]]:
    """Record the demonstration set of dataset seed ``seed`` (the paper's
    recipe without test runs, or ``recipe``; the simulator's sensor noise
    scaled by ``noise``, the teacher playing the person ``style``) and train
    a model on it, with the control libraries; returns (model, set of every
    run's seed). ``thresholds``: as for
    :func:`khepera.app.recognition.train_model`. ``per_skill``: a tuple of
    amounts (:func:`first_demonstrations`; None: all) gives a list of
    models, one per amount, all from the one recorded set."""
    models = []
    from khepera.app.dataset import Recipe, record_dataset
    from khepera.app.recognition import split_for_training
    from khepera.recording import load_demonstrations

    recipe = recipe or Recipe(test_runs=0)
    with tempfile.TemporaryDirectory(prefix="khepera-bench-control-") as tmp:
        say(f"recording the demonstration set of seed {seed}")
        manifest = record_dataset(tmp, seed, recipe=recipe, noise=noise, style=style)
        train_files, validation_files = split_for_training([tmp])
        from khepera.recording import open_recording

        recorded = load_demonstrations(train_files)
        validation = [open_recording(p) for p in validation_files]
        for amount in per_skill:
            demos = first_demonstrations(recorded, amount)
            models.append(train_on(demos, validation, seed, say, thresholds))
    seeds = {r["seed"] for r in manifest["runs"]}
    if tuple(per_skill) == (None,):
        return models[0], seeds
    return models, seeds


def train_on(
    demos: dict,
    validation: list,
    seed: int,
    say: Callable[[str], None] = lambda m: None,
    thresholds: str | tuple[int, int] = "auto",
) -> RecognitionModel:
    """The benchmark's model from demonstrations ``{skill: [Recording]}``
    (None: the whole-task runs) and validation runs: PSLH, PSLE and the
    Bayes filter, thresholds chosen on the validation runs, and the control
    libraries."""
    from khepera.app.recognition import train_model

    say("training the model (pslh, psle, bayes)")
    # The recipe the controllers were developed and measured with: the
    # thresholds chosen by the mean validation error of PSLH and an
    # uncapped PSLE. The recognition rule (the worse method, PSLE's cap
    # chosen) moved seed 0's thresholds and, on development seeds
    # 100-119, the gated task from 20 to 12 of 20 (docs/control.md).
    model = train_model(
        demos,
        validation,
        methods=("pslh", "psle", "bayes"),
        seed=seed,
        thresholds=thresholds,
        threshold_criterion="mean",
        psle_max_lengths=(None,),
        progress=say,
    )
    from khepera.app.control import add_control_libraries

    add_control_libraries(model, demos)
    return model


# --- one run -------------------------------------------------------------------------


@dataclass
class Outcome:
    """One run: success, stages, completion stage, counters."""

    success: bool
    stages: int
    completed_at: int | None = None
    contacts: int = 0
    stuck: int = 0
    fallbacks: int = 0
    loaded: bool = False
    unloaded: bool = False
    push_mm: float | None = None
    ended: str = "budget"
    notes: dict = field(default_factory=dict)


class _Episode:
    """Ends the loop when the judge says so."""

    def __init__(self, controller, judge: Judge):
        self.controller, self.judge = controller, judge

    def next_action(self, last):
        if self.judge.finished:
            return None
        return self.controller.next_action(last)

    def marks(self):
        return frozenset()


def run_one(
    scenario: str,
    seed: int,
    kind: str,
    model: RecognitionModel | None = None,
    budget: int | None = None,
    hands: bool = True,
    without: Collection[str] = frozenset(),
    noise: float = 1.0,
    style: str = "steady",
) -> Outcome:
    """One run of controller ``kind`` on ``scenario`` in the world of ``seed``,
    with the rules named in ``without`` switched off (sensor noise scaled by
    ``noise``; the teacher playing ``style``)."""
    from fakes.teacher import Teacher
    from khepera.app.control import controller_for
    from khepera.app.dataset import sim_url
    from khepera.robot import Khepera
    from khepera.stream import SensorMotorLoop

    demonstration = "corridor" if scenario.startswith("corridor") else scenario
    direction = scenario.split("_")[1] if scenario.startswith("corridor") else None
    url = sim_url(seed, noise) + ("" if hands else "&hands=0")
    with Khepera(url) as robot:
        simulator: Simulator = robot.port.simulator  # type: ignore[attr-defined]  # sim://
        world = lambda: simulator.world  # noqa: E731
        teacher = Teacher(
            demonstration,
            world,
            random.Random(f"khepera-teacher:{seed}"),
            rate_hz=RATE_HZ,
            direction=direction,
            style=style,
        )
        # Only the teacher drives without a model.
        assert kind == "teacher" or model is not None, "a PSL controller runs a trained model"
        trained = cast("RecognitionModel", model)
        if kind == "teacher":
            controller: Controller = teacher
        elif kind == "flat":
            controller = controller_for(trained, "flat", without=without)
        elif kind == "per_skill":
            controller = controller_for(
                trained, "skill", skill=_SKILL_OF[scenario], without=without
            )
        elif kind == "gated_oracle":
            controller = controller_for(
                trained, "gated_oracle", oracle=lambda: region_skill(world), without=without
            )
        else:
            controller = controller_for(
                trained, "gated", start=start_phase(trained, scenario), without=without
            )
        judge = Judge(scenario, world, teacher, None if kind == "teacher" else budget)
        SensorMotorLoop(
            robot, _Episode(controller, judge), rate_hz=RATE_HZ, subscribers=[judge]
        ).run()
        if judge.ended == "budget" and kind == "teacher":
            judge.ended = "teacher done"
    return Outcome(
        success=judge.success(),
        stages=judge.stages,
        completed_at=judge.completed_at,
        contacts=judge.contacts,
        stuck=judge.stuck,
        fallbacks=getattr(controller, "fallbacks", 0),
        loaded=judge.loaded,
        unloaded=judge.placed is not None,
        push_mm=judge.push_mm,
        ended=judge.ended,
    )


def start_phase(model: RecognitionModel, scenario: str) -> int | None:
    """The phase of the whole task (the model's task order, e.g. corridor,
    load, corridor, unload) in which ``scenario`` starts: the task at its
    beginning, a skill at its phase (``corridor_down``: the corridor after
    loading, from the loading end to the room). None without a task order."""
    order = ((model.training.get("control") or {}).get("order")) or []
    skill = _SKILL_OF[scenario]
    if not order or skill is None:
        return 0 if order else None
    phases = [i for i, s in enumerate(order) if s == skill]
    if not phases:
        return 0
    if scenario == "corridor_down":
        after_load = [i for i in phases if "load" in order[:i]]
        return (after_load or phases)[0]
    return phases[0]


def summarize(outcomes: list[Outcome]) -> dict:
    runs = len(outcomes)
    times = [o.completed_at / RATE_HZ for o in outcomes if o.success and o.completed_at]
    stages = sum(o.stages for o in outcomes)
    return {
        "success_rate": round(sum(o.success for o in outcomes) / runs, 4) if runs else None,
        "successes": sum(o.success for o in outcomes),
        "runs": runs,
        "median_time_s": round(statistics.median(times), 1) if times else None,
        "wall_contacts_per_run": round(sum(o.contacts for o in outcomes) / runs, 2),
        "stuck_episodes_per_run": round(sum(o.stuck for o in outcomes) / runs, 2),
        "fallback_rate": round(sum(o.fallbacks for o in outcomes) / stages, 4) if stages else 0,
        "loaded": sum(o.loaded for o in outcomes),
        "unloaded": sum(o.unloaded for o in outcomes),
        "ended": {
            e: sum(o.ended == e for o in outcomes) for e in sorted({o.ended for o in outcomes})
        },
    }


#: The model the units of :func:`_unit` drive with (set before they run; a
#: forked worker process inherits it instead of unpickling it per unit).
_MODEL: list = [None]


def _unit(
    scenario: str,
    seed: int,
    controllers,
    without=frozenset(),
    budget: int | None = None,
    hands: bool = True,
    noise: float = 1.0,
    style: str = "steady",
):
    """One scenario in the world of one seed (sensor noise scaled by
    ``noise``, the teacher playing ``style``): the teacher first (its
    duration sets the budget) unless ``budget`` is given, then each of
    ``controllers``. Returns (scenario, seed, budget, {kind: Outcome})."""
    out: dict[str, Outcome] = {}
    if budget is None:
        out["teacher"] = run_one(scenario, seed, "teacher", hands=hands, noise=noise, style=style)
        budget = int(math.ceil(BUDGET_FACTOR * out["teacher"].stages))
    for kind in controllers:
        if kind == "teacher" or (kind == "per_skill" and _SKILL_OF[scenario] is None):
            continue
        out[kind] = run_one(
            scenario,
            seed,
            kind,
            _MODEL[0],
            budget,
            hands=hands,
            without=without,
            noise=noise,
            style=style,
        )
    return scenario, seed, budget, out


def _unit_line(result) -> str:
    scenario, seed, _, out = result
    line = [f"{scenario} seed {seed}:"]
    line += [
        f"{kind} {'ok' if o.success else ('FAIL' if kind == 'teacher' else o.ended)}"
        for kind, o in out.items()
    ]
    return line[0] + " " + ", ".join(line[1:])


class _Runner:
    """Runs units of :func:`_unit` in this process (``jobs`` 1) or in
    ``jobs`` worker processes; results come back in the units' order, so the
    summaries do not depend on ``jobs``."""

    def __init__(self, model, jobs: int = 1, say=lambda m: None):
        self.jobs, self.say = max(1, int(jobs)), say
        _MODEL[0] = model
        self.pool = None
        if self.jobs > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(
                max_workers=self.jobs, mp_context=multiprocessing.get_context("fork")
            )

    def run(self, units: list[dict]) -> list:
        if self.pool is None:
            results = []
            for unit in units:
                results.append(_unit(**unit))
                self.say(_unit_line(results[-1]))
            return results
        from concurrent.futures import as_completed

        futures = [self.pool.submit(_unit, **unit) for unit in units]
        for future in as_completed(futures):
            self.say(_unit_line(future.result()))
        return [future.result() for future in futures]

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


def _check_disjoint(seeds, training_seeds) -> None:
    overlap = sorted(set(seeds) & set(training_seeds))
    if overlap:
        raise ConfigError(f"test seeds {overlap[:5]} were used in training; choose others.")


def _collect(results, controllers) -> dict:
    """{kind: {scenario: [Outcome, ...]}} in scenario then seed order."""
    per: dict[str, dict[str, list[Outcome]]] = {c: {} for c in controllers}
    for scenario, _, _, out in results:
        for kind, outcome in out.items():
            if kind in per:
                per[kind].setdefault(scenario, []).append(outcome)
    return per


def _summaries(per) -> dict:
    return {
        kind: {scenario: summarize(outs) for scenario, outs in cells.items()}
        for kind, cells in per.items()
    }


def benchmark(
    seeds: Sequence[int],
    controllers: Sequence[str] = CONTROLLERS,
    scenarios: Sequence[str] = SCENARIOS,
    model: RecognitionModel | None = None,
    training_seeds: Collection[int] = frozenset(),
    say: Callable[[str], None] = lambda m: None,
    hands: bool = True,
    without: Collection[str] = frozenset(),
    jobs: int = 1,
    noise: float = 1.0,
    style: str = "steady",
) -> dict:
    """Every controller of ``controllers`` on every scenario and test seed
    (``jobs`` worker processes; the result does not depend on it), the
    sensor noise scaled by ``noise`` and the teacher playing ``style``."""
    _check_disjoint(seeds, training_seeds)
    units = [
        dict(
            scenario=scenario,
            seed=seed,
            controllers=controllers,
            without=frozenset(without),
            hands=hands,
            noise=noise,
            style=style,
        )
        for scenario in scenarios
        for seed in seeds
    ]
    runner = _Runner(model, jobs, say)
    try:
        results = runner.run(units)
    finally:
        runner.close()
    result = {
        "benchmark": "control",
        "seeds": [seeds[0], seeds[-1]] if len(seeds) else [],
        "budget_factor": BUDGET_FACTOR,
        "hands": hands,
        "test_noise": noise,
        "style": style,
        "controllers": _summaries(_collect(results, controllers)),
    }
    if without:
        result["without"] = sorted(without)
    return result


def ablation(
    seeds: Sequence[int],
    controllers: Sequence[str] = CONTROLLERS,
    scenarios: Sequence[str] = SCENARIOS,
    model: RecognitionModel | None = None,
    training_seeds: Collection[int] = frozenset(),
    say: Callable[[str], None] = lambda m: None,
    hands: bool = True,
    jobs: int = 1,
    rules: Sequence[str] | None = None,
    noise: float = 1.0,
    style: str = "steady",
) -> dict:
    """The benchmark with every rule on, then with each rule of ``rules``
    (default all) off in turn, with the all-on runs' budgets (sensor noise
    scaled by ``noise``, the teacher playing ``style``). A rule is run
    only with the controllers it can act in (:attr:`Rule.controllers`); in
    the others its cells are the all-on ones (``acts_in`` says which)."""
    from khepera.app.control.rules import RULES

    _check_disjoint(seeds, training_seeds)
    kinds = tuple(c for c in controllers if c != "teacher")
    chosen = [r for r in RULES if rules is None or r.name in rules]
    runner = _Runner(model, jobs, say)
    try:
        say("all rules on")
        common = dict(hands=hands, noise=noise, style=style)
        base = runner.run(
            [
                dict(scenario=s, seed=seed, controllers=kinds, **common)
                for s in scenarios
                for seed in seeds
            ]
        )
        budgets = {(s, seed): budget for s, seed, budget, _ in base}
        all_on = _summaries(_collect(base, kinds))
        without: dict = {}
        for r in chosen:
            acting = tuple(k for k in kinds if k in r.controllers)
            say(f"without {r.name} ({', '.join(acting) or 'no controller chosen'})")
            runs = (
                runner.run(
                    [
                        dict(
                            scenario=s,
                            seed=seed,
                            controllers=acting,
                            **common,
                            without=frozenset({r.name}),
                            budget=budgets[(s, seed)],
                        )
                        for s in scenarios
                        for seed in seeds
                    ]
                )
                if acting
                else []
            )
            cells = _summaries(_collect(runs, acting))
            without[r.name] = {
                "acts_in": list(acting),
                "controllers": {k: cells.get(k, all_on.get(k, {})) for k in kinds},
            }
    finally:
        runner.close()
    return {
        "benchmark": "control-ablation",
        "seeds": [seeds[0], seeds[-1]] if seeds else [],
        "budget_factor": BUDGET_FACTOR,
        "hands": hands,
        "test_noise": noise,
        "style": style,
        "all_on": all_on,
        "without": without,
        "successes": _ablation_table(all_on, without, kinds),
        "buy_nothing": _buy_nothing(all_on, without, kinds),
    }


def _ablation_table(all_on, without, kinds) -> dict:
    """{kind: {scenario: {"all on": successes, rule: successes, ...}}}."""
    table: dict = {}
    for kind in kinds:
        for scenario, cell in all_on.get(kind, {}).items():
            row = table.setdefault(kind, {}).setdefault(
                scenario, {"all on": cell["successes"], "runs": cell["runs"]}
            )
            for name, off in without.items():
                row[name] = off["controllers"][kind][scenario]["successes"]
    return table


def _buy_nothing(all_on, without, kinds) -> list[str]:
    """The rules without which no scenario of any controller is worse by
    more than 1 run in 20."""
    found = []
    for name, off in without.items():
        worst = 0.0
        for kind in kinds:
            for scenario, cell in all_on.get(kind, {}).items():
                lost = cell["successes"] - off["controllers"][kind][scenario]["successes"]
                worst = max(worst, lost / cell["runs"] if cell["runs"] else 0.0)
        if worst <= 1 / 20:
            found.append(name)
    return found


def print_ablation(result: dict, scenarios: Sequence[str]) -> None:
    """The ablation as plain text: per controller, successes with all rules
    on and with each rule off ("=": the rule does not act there)."""
    width = 14
    for kind, cells in result["successes"].items():
        print(f"\n{kind}")
        print(f"{'rule off':<20}" + "".join(f"{s:>{width}}" for s in scenarios if s in cells))
        rows = ["all on"] + list(result["without"])
        for name in rows:
            line = f"{name:<20}"
            for s in scenarios:
                if s not in cells:
                    continue
                row = cells[s]
                if name == "all on":
                    text = f"{row['all on']}/{row['runs']}"
                elif kind not in result["without"][name]["acts_in"]:
                    text = "="
                else:
                    delta = row[name] - row["all on"]
                    text = f"{row[name]}/{row['runs']}" + (f" ({delta:+d})" if delta else "")
                line += f"{text:>{width}}"
            print(line)
    print(
        "\nrules that buy nothing here (no cell worse by more than 1 run in 20): "
        + (", ".join(result["buy_nothing"]) or "none")
    )


def _model_for(args, controllers, say, style: str = "steady"):
    """The model to drive with (loaded, or trained here at ``--noise`` with
    the teacher playing ``style``) and the seeds of the runs it was trained on."""
    from khepera.app.recognition import RecognitionModel

    if not any(c != "teacher" for c in controllers):
        return None, set()
    if args.model:
        return RecognitionModel.load(args.model), set()
    model, training_seeds = train(args.train_seed, say, noise=args.noise, style=style)
    assert isinstance(model, RecognitionModel)  # one amount (all): the model itself
    if args.save_model:
        model.save(args.save_model)
    return model, training_seeds


def _print_table(result, scenarios) -> None:
    print(f"{'controller':<13}" + "".join(f"{s:>15}" for s in scenarios))
    for kind, per in result["controllers"].items():
        cells = [
            f"{per[s]['successes']}/{per[s]['runs']}" if per.get(s) else "-" for s in scenarios
        ]
        print(f"{kind:<13}" + "".join(f"{c:>15}" for c in cells))


def _run_curve(args, controllers, scenarios, without, style, test_noise, say) -> int:
    """``--curve``: one model per amount of demonstrations, all from the one
    recorded set, each benchmarked; one row per amount."""
    curve = parse_curve(args.curve)
    if args.model:
        raise ConfigError("--curve trains its own models from --train-seed; it cannot use --model.")
    if args.save_model:
        raise ConfigError("--curve trains one model per amount; --save-model saves one.")
    models, training_seeds = train(
        args.train_seed, say, noise=args.noise, style=style, per_skill=tuple(curve)
    )
    if not isinstance(models, list):  # --curve all: train gives the one model itself
        models = [models]
    rows = []
    for amount, model in zip(curve, models):
        say(f"{amount or 'all'} demonstrations per skill")
        row = benchmark(
            list(args.seeds),
            controllers,
            scenarios,
            model,
            training_seeds,
            say,
            without=without,
            jobs=args.jobs,
            noise=test_noise,
            style=style,
        )
        row["per_skill"] = amount
        row["demonstrations"] = (
            {str(k): v for k, v in model.training.get("skills", {}).items()}
            if isinstance(model.training.get("skills"), dict)
            else None
        )
        rows.append(row)
    result = {
        "benchmark": "control",
        "curve": rows,
        "train_seed": args.train_seed,
        "train_noise": args.noise,
        "test_noise": test_noise,
        "style": style,
    }
    if without:
        result["without"] = sorted(without)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"{'per skill':<10}" + "".join(f"{c + ' ' + s:>24}" for c in controllers for s in scenarios)
    )
    for row in rows:
        cells = []
        for c in controllers:
            for s in scenarios:
                r = row["controllers"].get(c, {}).get(s)
                cells.append(f"{r['successes']}/{r['runs']}" if r else "-")
        print(f"{str(row['per_skill'] or 'all'):<10}" + "".join(f"{x:>24}" for x in cells))
    return 0


def run(args: argparse.Namespace) -> int:
    from khepera.app.control import parse_without

    controllers = _subset(args.controllers, CONTROLLERS, "controllers")
    scenarios = _subset(args.scenarios, SCENARIOS, "scenarios")
    try:
        without = parse_without(args.without)
    except ConfigError as error:
        print(f"khepera bench control: {error}", file=sys.stderr)
        return 2
    if args.ablation and without:
        raise ConfigError(
            "--ablation switches every rule off in turn; --without does not apply with it."
        )

    def say(message: str) -> None:
        print(f"bench control: {message}", file=sys.stderr, flush=True)

    from khepera.app.dataset import check_style

    style = check_style(args.style)
    test_noise = args.noise if args.test_noise is None else args.test_noise
    if args.curve is not None:
        if args.ablation:
            raise ConfigError(
                "--curve benchmarks one model per amount; --ablation does not apply with it."
            )
        return _run_curve(args, controllers, scenarios, without, style, test_noise, say)
    model, training_seeds = _model_for(args, controllers, say, style)
    options = dict(jobs=args.jobs, noise=test_noise, style=style)
    if args.ablation:
        result = ablation(
            list(args.seeds), controllers, scenarios, model, training_seeds, say, **options
        )
    else:
        result = benchmark(
            list(args.seeds),
            controllers,
            scenarios,
            model,
            training_seeds,
            say,
            without=without,
            **options,
        )
    result["train_seed"] = None if args.model else args.train_seed
    result["train_noise"] = None if args.model else args.noise
    if args.json:
        print(json.dumps(result, indent=2))
    elif args.ablation:
        print_ablation(result, scenarios)
    else:
        _print_table(result, scenarios)
    return 0
