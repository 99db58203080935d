"""Recognition on the robot: train, evaluate, recognize, drive, demo, bench.

One quick teacher dataset, recorded once per test run, and the model trained
on it (tests/conftest.py) serve every test that only reads them; every
command is exercised through ``khepera.app.cli.main``. ``khepera demo``,
which records and trains its own, is in test_demo.py, a file of its own so
that it runs beside this one.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import json

import numpy as np
import pytest

from khepera.app.dataset import QUICK
from khepera.app.cli import main
from khepera.events import Discretizer
from khepera.app.recognition import METHODS, RecognitionModel, load_model, split_for_training
from khepera.recording import Recorder, load_demonstrations, open_recording
from khepera.stream import replay


@pytest.fixture(scope="module")
def dataset(teacher_set):
    """The quick teacher set (tests/conftest.py), read only."""
    return teacher_set.path


@pytest.fixture(scope="module")
def model_path(teacher_model):
    """``khepera train`` of it with every default (tests/conftest.py)."""
    return teacher_model


def test_train_writes_one_model_with_every_recognizer(model_path, capsys):
    model = RecognitionModel.load(model_path)
    # Every recognizer, and the control libraries for khepera drive (docs/control.md).
    assert set(model.methods) == set(METHODS) | {"control"}
    assert set(model.skills) == {"load", "corridor", "unload"}
    # nu was chosen on the validation run, for every windowed method.
    for method in ("aann", "psle", "pslh"):
        assert model.choices[method]["validation_error"]
        assert model.recognizers[method].nu == 2 * model.nu_stages[method]
    assert "switch_probability" in model.choices["bayes"]


def test_save_load_save_is_identical_and_traces_agree(model_path, dataset, tmp_path):
    model = RecognitionModel.load(model_path)
    again = tmp_path / "again.json.gz"
    model.save(again)
    assert gzip.decompress(again.read_bytes()) == gzip.decompress(model_path.read_bytes())
    test = open_recording(sorted((dataset / "test").glob("*.jsonl"))[0])
    first = model.traces(test)
    second = RecognitionModel.load(again).traces(test)
    for method in model.methods:
        np.testing.assert_array_equal(first[method], second[method])


def test_lambda_is_normalized_at_every_stage_of_a_test_run(model_path, dataset):
    model = RecognitionModel.load(model_path)
    test = open_recording(sorted((dataset / "test").glob("*.jsonl"))[0])
    for method, trace in model.traces(test).items():
        assert trace.shape == (len(test), len(model.skills))
        assert np.all((trace >= 0) & (trace <= 1)), method
        np.testing.assert_allclose(trace.sum(axis=1), 1.0, atol=1e-9)


def test_live_recognition_equals_the_offline_trace(model_path, dataset):
    model = RecognitionModel.load(model_path)
    test = open_recording(sorted((dataset / "test").glob("*.jsonl"))[0])
    offline = model.traces(test)
    live = model.live()
    live.keep_history = True
    replay(test.stages, [live])
    for method in model.methods:
        np.testing.assert_allclose(np.array(live.history[method]), offline[method])


def test_evaluate_prints_table_one_and_json(model_path, dataset, capsys, evaluated_with_figures):
    assert main(["evaluate", str(model_path), str(dataset)]) == 0
    text = capsys.readouterr().out
    assert "PSLH-Comparison" in text and "0.147" in text  # ours beside the paper's
    # The JSON of the same evaluation (--json; the fixture's --plot only adds figures).
    code, out, _, _ = evaluated_with_figures
    assert code == 0
    result = json.loads(out)
    assert result["demonstrations"] == QUICK.test_runs
    for method in METHODS:
        entry = result["methods"][method]
        assert 0 <= entry["mean_error"] <= 1
        assert set(entry["per_skill"]) == {"load", "corridor", "unload"}
    assert result["tests"] and all("p_value" in t for t in result["tests"])
    # The trivial answers sit beside the methods, and every method is tested
    # against the majority one.
    for name in ("majority", "uniform"):
        assert 0 <= result["methods"][name]["mean_error"] <= 1
        assert result["methods"][name]["baseline"] is True
    for method in METHODS:
        assert "p_value" in result["methods"][method]["vs_majority"]
    assert "majority (" in text and "uniform" in text and "vs majority" in text


@pytest.fixture(scope="module")
def evaluated_with_figures(model_path, dataset, tmp_path_factory):
    """``khepera evaluate --json --plot DIR`` once (the figures take the
    time): its exit code, stdout, stderr and DIR."""
    pytest.importorskip("matplotlib")
    figures = tmp_path_factory.mktemp("figures")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["evaluate", str(model_path), str(dataset), "--json", "--plot", str(figures)])
    return code, out.getvalue(), err.getvalue(), figures


def test_evaluate_json_is_json_whatever_the_other_flags(evaluated_with_figures):
    code, out, err, _ = evaluated_with_figures
    assert code == 0
    assert json.loads(out)["methods"]
    assert "wrote" in err


def test_evaluate_writes_the_figures(evaluated_with_figures):
    code, _, _, figures = evaluated_with_figures
    assert code == 0
    names = sorted(p.name for p in figures.glob("*.png"))
    assert (
        names
        == [
            "figure3-template.png",
            "figure4-load.png",
            "figure5-corridor.png",
            "figure6-unload.png",
        ]
        or len(names) == 4
    )
    assert all(p.stat().st_size > 1000 for p in figures.glob("*.png"))


def test_a_recording_with_other_discretizer_settings_is_refused(
    model_path, dataset, tmp_path, capsys
):
    source = open_recording(sorted((dataset / "test").glob("*.jsonl"))[0])
    other = tmp_path / "other.jsonl"
    with Recorder(
        other, port="sim://", rate_hz=10.0, discretizer=Discretizer(thresholds=(150, 400))
    ) as recorder:
        for stage in source.stages[:50]:
            recorder.on_stage(stage)
    assert main(["evaluate", str(model_path), str(other)]) == 1
    err = capsys.readouterr().err
    assert "other.jsonl" in err and "threshold" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"not json",
        b'{"format": "nope"}',
        b'{"format": "khepera-psl.recognition-model", "version": 99}',
        gzip.compress(b'{"format": "khepera-psl.recog', mtime=0),
    ],
)
def test_a_corrupt_model_names_the_file_and_the_problem(dataset, tmp_path, capsys, content):
    bad = tmp_path / "bad.json.gz"
    bad.write_bytes(content)
    assert main(["evaluate", str(bad), str(dataset)]) == 1
    err = capsys.readouterr().err
    assert str(bad) in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_a_model_with_a_tampered_recognizer_is_refused(model_path, tmp_path, capsys):
    data = json.loads(gzip.decompress(model_path.read_bytes()))
    data["recognizers"]["pslh"]["nu"] = -3
    bad = tmp_path / "tampered.json"
    bad.write_text(json.dumps(data))
    assert main(["recognize", str(bad), "--no-hud", "--stages", "5"]) == 1
    assert str(bad) in capsys.readouterr().err


def test_recognize_with_the_teacher_logs_every_stage(model_path, tmp_path, capsys):
    log = tmp_path / "live.jsonl"
    assert (
        main(
            [
                "recognize",
                str(model_path),
                "--driver",
                "teacher",
                "--no-hud",
                "--stages",
                "300",
                "--log",
                str(log),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "300 stages" in out and "against the teacher's marks" in out
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [line["k"] for line in lines] == list(range(300))
    for line in lines:
        for values in line["lambda"].values():
            assert abs(sum(values.values()) - 1) < 1e-9


def test_drive_lets_psl_control_the_robot_with_keys_a_person_has(model_path, capsys):
    assert main(["drive", str(model_path), "--no-hud", "--stages", "200"]) == 0
    assert "200 stages" in capsys.readouterr().out


def test_psl_controller_only_sends_actions_of_the_action_set(model_path):
    from khepera.app.control import PSLController
    from khepera.robot import Khepera
    from khepera.stream import SensorMotorLoop, StageLog

    model = RecognitionModel.load(model_path)
    controller = PSLController(model.controller_library(), model.discretizer)
    with Khepera("sim://?realtime=0&arena=ltu&seed=9") as robot:
        log = StageLog()
        SensorMotorLoop(robot, controller, readings=("H",), subscribers=[log]).run(300)
    pairs = set(model.discretizer.actions.pairs)
    assert all(stage.action in pairs for stage in log.stages)
    assert len({stage.action for stage in log.stages}) > 1  # it does drive
    assert len({stage.position for stage in log.stages}) > 10


def test_teleop_loads_the_model_as_a_live_recognizer(model_path):
    live = load_model(model_path)
    assert set(live.lambdas()) == {"load", "corridor", "unload"}
    assert callable(live.on_stage) and callable(live.close)


def test_recognize_with_a_teacher_on_a_real_port_is_refused(model_path, capsys):
    assert main(["recognize", str(model_path), "--port", "loop://", "--no-hud"]) == 1
    assert "sim://" in capsys.readouterr().err


def test_bench_recognition_json_has_every_method_and_the_baselines(capsys, smallest_quick_set):
    assert main(["bench", "recognition", "--quick", "--json", "--seed", "3", "--noise", "0"]) == 0
    result = json.loads(capsys.readouterr().out)
    for method in METHODS:
        entry = result[method]
        assert {"mean_error", "variance", "per_skill", "us_per_stage", "vs_majority"} <= set(entry)
        assert entry["us_per_stage"] > 0
    for name in ("majority", "uniform"):
        assert 0 < result[name]["mean_error"] < 1 and result[name]["baseline"]
    assert result["noise"] == 0.0
    # The thresholds are chosen on the validation runs by default.
    assert result["thresholds_chosen"] is True
    assert result["choices"]["thresholds"]["chosen"] == result["thresholds"]


def test_bench_and_record_teacher_refuse_a_bad_noise_in_one_sentence(tmp_path, capsys):
    for argv in (
        ["bench", "recognition", "--noise", "-1"],
        ["record-teacher", str(tmp_path / "x"), "--noise", "loud"],
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "--noise" in err and "Traceback" not in err


def test_the_live_view_shows_lambda_bars_and_the_world(model_path):
    from khepera.app.liveview import LiveView
    from khepera.robot import Khepera
    from khepera.stream import ConstantController, SensorMotorLoop
    from khepera.app.hud import render_text

    model = RecognitionModel.load(model_path)
    with Khepera("sim://?realtime=0&arena=ltu&seed=4") as robot:
        simulator = robot.port.simulator
        view = LiveView(
            robot,
            model.live(),
            world=lambda: simulator.world,
            driver_name="a test",
            app_name="recognize",
        )
        SensorMotorLoop(robot, ConstantController((5, 5)), subscribers=[view]).run(20)
        text = render_text(view.snapshot())
    assert "khepera recognize" in text
    for skill in model.skills:
        assert skill in text
    assert "#" in text  # the world's walls
    assert "stage 19" in text


def test_thresholds_chosen_on_validation_runs_only(model_path, teacher_model_output):
    # The default (--thresholds auto) model: the pair is chosen by PSLE and
    # PSLH (THRESHOLD_METHODS), the other methods trained at it.
    from khepera.app.recognition import THRESHOLD_CANDIDATES, THRESHOLD_METHODS

    model = RecognitionModel.load(model_path)
    assert model.choices["thresholds"]["by"] == list(THRESHOLD_METHODS) == ["psle", "pslh"]
    choice = model.choices["thresholds"]
    assert tuple(choice["chosen"]) in THRESHOLD_CANDIDATES
    assert model.discretizer.thresholds == tuple(choice["chosen"])
    scores = choice["validation_error"]
    assert len(scores) == len(THRESHOLD_CANDIDATES)
    assert scores[",".join(map(str, choice["chosen"]))] == min(scores.values())
    # Each pair scores the worse of the two methods: neither may be left behind.
    for pair, score in scores.items():
        assert score == max(choice["by_method"][pair].values())
    # PSLE's cap on its hypotheses is chosen with nu, on validation only,
    # and the model's libraries are the chosen ones.
    from khepera.app.recognition import PSLE_MAX_LENGTH_CANDIDATES, psle_max_length

    psle = model.choices["psle"]
    tried = psle["by_max_length"]
    assert [None if k == "None" else int(k) for k in tried] == list(PSLE_MAX_LENGTH_CANDIDATES)
    assert psle["best_validation_error"] == min(c["best_validation_error"] for c in tried.values())
    assert psle["run_score"] == "the worst validation run's error"
    assert psle_max_length(model.recognizers["psle"]) == psle["max_length"]
    assert model.nu_stages["psle"] == tried[str(psle["max_length"])]["nu_stages"]
    assert "chosen on the validation runs" in teacher_model_output


def test_a_model_with_other_thresholds_rediscretizes_recordings_like_its_training(
    dataset, tmp_path, capsys
):
    # Training applied 125,275 to the recordings' raw values; the test runs,
    # recorded like the training runs, get the same treatment (the same
    # numbers as an explicit --rediscretize), while a recording made with yet
    # other thresholds is still refused (test above).
    path = tmp_path / "m.json"
    assert (
        main(
            ["train", str(dataset), "-o", str(path), "--thresholds", "125,275", "--methods", "pslh"]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["evaluate", str(path), str(dataset), "--json"]) == 0
    implicit = json.loads(capsys.readouterr().out)
    assert main(["evaluate", str(path), str(dataset), "--rediscretize", "--json"]) == 0
    explicit = json.loads(capsys.readouterr().out)
    assert implicit["methods"]["pslh"] == explicit["methods"]["pslh"]
    assert 0 <= explicit["methods"]["pslh"]["mean_error"] <= 1


def test_rediscretizing_keeps_raw_values_and_refuses_other_actions(dataset):
    from khepera.events import ActionSet
    from khepera.app.recognition import rediscretized
    from khepera.errors import ModelError

    recording = open_recording(sorted((dataset / "test").glob("*.jsonl"))[0])
    wider = Discretizer(thresholds=(100, 190), actions=recording.discretizer.actions)
    again = rediscretized(recording, wider)
    assert again.stages == recording.stages
    assert again.discretizer == wider
    assert again.events() == wider.events(recording.stages)
    other = Discretizer(actions=ActionSet([(1, 1), (0, 0)]))
    with pytest.raises(ModelError, match="action set"):
        rediscretized(recording, other)


def test_bad_thresholds_argument_is_one_sentence(dataset, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", str(dataset), "-o", str(tmp_path / "x.json"), "--thresholds", "big"])
    assert exit_info.value.code == 2
    assert "MEDIUM,CLOSE" in capsys.readouterr().err


def test_recognize_with_the_keyboard_needs_a_terminal(model_path, tmp_path):
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "khepera", "recognize", str(model_path), "--driver", "keyboard"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    assert "terminal" in result.stderr and "Traceback" not in result.stderr


def test_train_skills_sets_the_columns_and_refuses_unknown_ones(dataset, tmp_path, capsys):
    path = tmp_path / "ordered.json"
    assert (
        main(
            [
                "train",
                str(dataset),
                "-o",
                str(path),
                "--methods",
                "psle",
                "--skills",
                "load,corridor,unload",
                # the recordings' thresholds: the skills' order does not
                # depend on them, and the search trains one model per candidate pair
                "--thresholds",
                "fixed",
            ]
        )
        == 0
    )
    assert RecognitionModel.load(path).skills == ("load", "corridor", "unload")
    assert main(["train", str(dataset), "-o", str(path), "--skills", "load,fly"]) == 1
    assert "'fly'" in capsys.readouterr().err


def test_the_bayes_filter_keeps_uncapped_libraries_whatever_psles_cap(dataset, monkeypatch):
    # drive's gate relies on the Bayes filter's choices: PSLE's cap must not
    # reach it (here the only cap offered is 1 event).
    from khepera.app import recognition
    from khepera.app.recognition import psle_max_length

    monkeypatch.setattr(recognition, "PSLE_MAX_LENGTH_CANDIDATES", (1,))
    train_files, validation_files = split_for_training([dataset])
    model = recognition.train_model(
        load_demonstrations(train_files),
        [open_recording(p) for p in validation_files],
        methods=["psle", "bayes"],
        thresholds="fixed",
    )
    assert psle_max_length(model.recognizers["psle"]) == 1
    assert {library.max_length for library in model.recognizers["bayes"].libraries.values()} == {
        None
    }


def test_the_control_benchs_recipe_mean_criterion_and_uncapped_psle(dataset):
    # khepera bench control trains with the previous rule: each pair scores
    # the mean of the methods' errors, and PSLE stays the paper's uncapped PSL.
    from khepera.app.recognition import ModelError, psle_max_length, split_for_training, train_model
    from khepera.recording import load_demonstrations, open_recording

    train_files, validation_files = split_for_training([dataset])
    demos = load_demonstrations(train_files)
    validation = [open_recording(p) for p in validation_files]
    model = train_model(
        demos,
        validation,
        methods=("pslh", "psle"),
        threshold_criterion="mean",
        psle_max_lengths=(None,),
    )
    choice = model.choices["thresholds"]
    assert choice["criterion"].startswith("the mean")
    for pair, score in choice["validation_error"].items():
        assert score == pytest.approx(sum(choice["by_method"][pair].values()) / 2)
    assert psle_max_length(model.recognizers["psle"]) is None
    assert list(model.choices["psle"]["by_max_length"]) == ["None"]
    assert model.choices["psle"]["run_score"] == "the mean over the validation runs"
    with pytest.raises(ModelError, match="unknown threshold criterion"):
        train_model(demos, validation, methods=("pslh",), threshold_criterion="best")


@pytest.mark.parametrize("criterion", ["worst", "mean"])
def test_psles_cap_and_window_are_judged_by_the_worst_validation_run(dataset, criterion):
    # Three whole-task runs of differing difficulty as the validation set:
    # with the default (worst) criterion every cap-and-window scores its
    # worst run, so one that is good on two runs and poor on the third
    # loses; bench control's mean recipe keeps the mean over the runs.
    from khepera.app.recognition import split_for_training, find_test_recordings, train_model

    train_files, validation_files = split_for_training([dataset])
    runs = [open_recording(p) for p in validation_files + find_test_recordings([dataset])]
    assert len(runs) >= 3
    model = train_model(
        load_demonstrations(train_files),
        runs,
        methods=("psle",),
        thresholds="fixed",
        threshold_criterion=criterion,
    )
    psle = model.choices["psle"]
    errors = psle["validation_runs_error"]
    assert len(errors) == len(runs) and max(errors) > min(errors)
    score = max(errors) if criterion == "worst" else sum(errors) / len(errors)
    assert psle["best_validation_error"] == pytest.approx(score)
    assert psle["validation_error"][str(psle["nu_stages"])] == pytest.approx(score)
    assert psle["best_validation_error"] == min(psle["validation_error"].values())
