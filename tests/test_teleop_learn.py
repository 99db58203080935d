"""``teleop --learn`` in process: scripted keys against the simulated robot in
virtual time. The robot learns while it is taught, drives when handed the
wheels (``p``), gives them back at any movement key; the autonomous stages
are recorded as such and not learned; the model written equals the one
``khepera train --marks`` builds from the recordings."""

from __future__ import annotations

from dataclasses import replace

import pytest

from khepera import register_sim_scheme

register_sim_scheme()
from khepera.app.hud import HudSnapshot, render_text
from khepera.app.live import Autopilot, LiveLearner, train_from_recordings
from khepera.app.recognition import RecognitionModel
from khepera.errors import ConfigError
from khepera.events import Discretizer
from khepera.ports import open_port
from khepera.recording import open_recording
from khepera.robot import Khepera
from teleop.app import TeleopApp as _TeleopApp
from teleop.keymap import KeyMap
from teleop.keys import ScriptedKeys
from wiretap import WireTap

URL = "sim://?arena=ltu&seed=1&realtime=0"


def TeleopApp(*args, **kwargs):
    """The teleop app as the command makes it: the application's autopilot
    and HUD snapshots injected."""
    return _TeleopApp(*args, autopilot_factory=Autopilot, snapshot_type=HudSnapshot, **kwargs)


def test_a_learner_without_an_autopilot_is_refused(wired):
    robot, _ = wired
    with pytest.raises(TypeError, match="autopilot_factory"):
        _TeleopApp(robot, ScriptedKeys([]), learner=learner_for())


@pytest.fixture
def wired():
    tap = WireTap(open_port(URL, baudrate=38400, timeout=0.5))
    robot = Khepera(URL, port=tap)
    yield robot, tap
    robot.close()


def stage_actions(tap: WireTap) -> list[str]:
    commands = tap.commands()
    return [c for c, after in zip(commands, commands[1:]) if c.startswith("D") and after == "N"]


class Snapshots:
    def __init__(self):
        self.shown = []

    def show(self, snapshot, force=False):
        self.shown.append(snapshot)


def learner_for(skills=("load", "corridor")):
    return LiveLearner(Discretizer(actions=KeyMap.default().action_set()), list(skills))


def recordings_of(app):
    return [open_recording(path) for path in app.result.recordings]


def test_teach_hand_over_take_back_save_and_quit(wired, tmp_path):
    robot, tap = wired
    model_path = tmp_path / "live.json"
    keys = ScriptedKeys.at_stages(
        {
            1: "1",
            2: "i",
            12: "j",
            16: "i",
            26: "l",
            30: "i",
            40: "p",
            60: "j",
            64: "2",
            66: "i",
            70: "w",
            75: "ctrl-c",
        }
    )
    display = Snapshots()
    app = TeleopApp(
        robot,
        keys,
        record_dir=tmp_path,
        skills=["load", "corridor"],
        learner=learner_for(),
        model_path=model_path,
        display=display,
    )
    result = app.run(max_stages=200)
    assert result.stop_reason == "quit (ctrl-c)"
    assert tap.commands()[-1] == "D,0,0"
    actions = stage_actions(tap)
    # PSL drove stages 40..59 with what it learned: forward, as it was taught.
    assert actions[40:60].count("D,5,5") >= 10
    assert actions[60:64] == ["D,-3,3"] * 4  # j took the wheels back at once
    (recording,) = recordings_of(app)
    assert recording.autonomous == frozenset(range(40, 60))
    assert {s for s in recording.stages[40:60] for s in s.marks} == {"load"}
    # w at stage 70 stops the robot (it stays stopped until the next key) and
    # writes the model after that stage: train --marks of those 71 stages.
    assert actions[66:70] == ["D,5,5"] * 4 and set(actions[70:75]) == {"D,0,0"}
    saved = RecognitionModel.load(model_path)
    assert saved.training["taught_stages"] + saved.training["autonomous_stages"] == 71
    first = replace(
        recording,
        stages=recording.stages[:71],
        autonomous=frozenset(i for i in recording.autonomous if i < 71),
    )
    assert saved.to_dict() == train_from_recordings([first]).to_dict()
    # And the whole session's model is train --marks of the whole recording.
    assert app.learner.to_dict() == train_from_recordings([recording]).to_dict()
    assert app.learner.autonomous_stages == 20
    # The HUD said who drove, which skill, and the learn keys.
    texts = [render_text(s) for s in display.shown]
    assert any("driving PSL, doing load" in t for t in texts)
    # The HUD's action while PSL drives is what the robot was sent, not the latch.
    assert any(s.driver == "PSL" and s.action == (5, 5) for s in display.shown)
    assert any("driving teacher  (p: hand over to PSL)" in t for t in texts)
    assert "p: hand over to PSL / take back" in texts[-1]
    assert any("saved the model" in s.message for s in display.shown)
    assert display.shown[-1].lambdas is not None and set(display.shown[-1].lambdas) == {
        "load",
        "corridor",
    }


def test_r_starts_the_next_file_and_a_new_demonstration(wired, tmp_path):
    robot, _ = wired
    keys = ScriptedKeys.at_stages(
        {0: ["1", "i"], 10: "r", 11: "l", 20: "r", 21: ["1", "2"], 30: "ctrl-c"}
    )
    app = TeleopApp(
        robot,
        keys,
        record_dir=tmp_path,
        skills=["load", "corridor"],
        learner=learner_for(),
        model_path=tmp_path / "m.json",
    )
    app.run(max_stages=100)
    recordings = recordings_of(app)
    assert [len(r.stages) for r in recordings] == [10, 10, 10]
    assert [r.header.metadata["learn"]["part"] for r in recordings] == [1, 2, 3]
    model = app.learner.model()
    assert model.training["runs"] == 3
    assert model.to_dict() == train_from_recordings(recordings).to_dict()


def test_psl_with_nothing_learned_stops_and_says_why(wired, tmp_path):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({0: "p", 10: "ctrl-c"})  # before anything is taught
    display = Snapshots()
    app = TeleopApp(robot, keys, learner=learner_for(), display=display)
    app.run(max_stages=50)
    assert set(stage_actions(tap)) == {"D,0,0"}
    assert any("nothing to predict" in s.message for s in display.shown)


def test_dead_man_takes_the_wheels_from_psl(wired, tmp_path):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({0: ["1", "i"], 8: "i", 9: "p", 60: "ctrl-c"})
    display = Snapshots()
    app = TeleopApp(
        robot, keys, learner=learner_for(), display=display, deadman=1.0, skills=["load"]
    )
    app.run(max_stages=100)
    actions = stage_actions(tap)
    # Taught forward for stages 0..8; PSL drives on from stage 9 until no key
    # has come for 1 s (stage 19), then stops and the person has the wheels.
    assert app.learner.autonomous_stages == 10 and "D,5,5" in actions[9:19]
    assert set(actions[19:60]) == {"D,0,0"}
    assert app.driver == "teacher"
    assert any("dead-man" in s.message and "PSL stopped" in s.message for s in display.shown)


def test_a_key_map_that_binds_the_learn_keys_is_refused(wired):
    robot, _ = wired
    keymap = KeyMap.from_dict({"commands": {"record": ["p"]}})
    with pytest.raises(ConfigError, match="binds p, which live learning needs"):
        TeleopApp(robot, ScriptedKeys([]), keymap, learner=learner_for())


def test_without_a_learner_p_and_w_mean_nothing(wired):
    robot, _ = wired
    display = Snapshots()
    app = TeleopApp(robot, ScriptedKeys.at_stages({1: "p", 2: "w"}), display=display)
    app.run(max_stages=5)
    assert any("p: not bound" in s.message for s in display.shown)
    assert display.shown[-1].driver is None


def test_teleop_learn_options_that_cannot_work_are_one_sentence(tmp_path, capsys):
    from khepera.app.cli import main

    assert main(["teleop", "--nu", "5"]) == 1
    assert "--nu is the window of a model learned live" in capsys.readouterr().err
    assert main(["teleop", "--learn", str(tmp_path)]) == 1
    assert "is a directory, not a model file" in capsys.readouterr().err
    assert main(["teleop", "--learn", str(tmp_path / "m.json"), "--model", "x.json"]) == 1
    assert "--model is not needed" in capsys.readouterr().err
    assert main(["teleop", "--learn", str(tmp_path / "no" / "m.json")]) == 1
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "junk.json").write_text("{}")
    assert main(["teleop", "--learn", str(tmp_path / "junk.json")]) == 1
    assert "is not a khepera-psl recognition model" in capsys.readouterr().err
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_the_stop_key_takes_the_wheels_back_and_stops(wired):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({0: ["1", "i"], 20: "p", 30: "space", 40: "ctrl-c"})
    app = TeleopApp(robot, keys, learner=learner_for(), skills=["load"])
    app.run(max_stages=100)
    actions = stage_actions(tap)
    assert app.learner.autonomous_stages == 10
    assert set(actions[30:40]) == {"D,0,0"} and app.driver == "teacher"


def test_writing_a_slow_model_does_not_trip_the_stall_watchdog(wired, tmp_path, monkeypatch):
    import time

    robot, tap = wired
    learner = learner_for()
    slow = learner.save

    def save(path):
        time.sleep(0.6)  # a big library: seconds to write
        return slow(path)

    monkeypatch.setattr(learner, "save", save)
    keys = ScriptedKeys.at_stages({0: ["1", "i"], 10: "w", 15: "ctrl-c"})
    app = TeleopApp(
        robot,
        keys,
        learner=learner,
        skills=["load"],
        stall_limit=0.2,
        model_path=tmp_path / "m.json",
    )
    result = app.run(max_stages=100)
    assert result.stop_reason == "quit (ctrl-c)" and app.model_saves == 1
    assert stage_actions(tap)[10] == "D,0,0"  # stopped before writing
    assert RecognitionModel.load(tmp_path / "m.json").training["taught_stages"] == 11
