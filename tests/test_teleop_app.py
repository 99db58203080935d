"""The teleop app driven by scripted keys against the simulated robot in
virtual time: the D commands on the wire, the recordings and their marks,
the teacher's hands, and the motors stopping on every way out."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest

from khepera import register_sim_scheme

register_sim_scheme()  # sim:// URLs opened with serial.serial_for_url directly
from khepera.app.hud import HudSnapshot, render_text
from khepera.errors import KheperaError, ModelError
from khepera.events import DEFAULT_ACTIONS
from khepera.ports import open_port
from khepera.recording import open_recording
from khepera.robot import Khepera
from khepera.stage import Stage
from teleop.app import LoopStalled, SignalGuard, TeleopApp
from teleop.keymap import KeyMap
from teleop.keys import ScriptedKeys
from wiretap import WireTap

URL = "sim://?arena=ltu&seed=1&realtime=0"


@pytest.fixture
def wired():
    """(robot, tap): a virtual-time simulated robot whose writes are kept."""
    tap = WireTap(open_port(URL, baudrate=38400, timeout=0.5))
    robot = Khepera(URL, port=tap)
    yield robot, tap
    robot.close()


def drive_commands(tap: WireTap) -> list[str]:
    return [c for c in tap.commands() if c.startswith("D")]


def stage_actions(tap: WireTap) -> list[str]:
    """The D command of each stage: every D that an N follows."""
    commands = tap.commands()
    return [c for c, after in zip(commands, commands[1:]) if c.startswith("D") and after == "N"]


def test_keys_latch_actions_onto_the_wire_stage_by_stage_and_quit_stops(wired):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({2: "i", 5: "j", 7: "up", 9: "space", 11: ",", 13: "ctrl-c"})
    result = TeleopApp(robot, keys).run(max_stages=100)
    assert result.stages == 13 and result.stop_reason == "quit (ctrl-c)"
    assert stage_actions(tap) == (
        ["D,0,0"] * 2
        + ["D,5,5"] * 3
        + ["D,-3,3"] * 2
        + ["D,5,5"] * 2
        + ["D,0,0"] * 2
        + ["D,-5,-5"] * 2
    )
    assert tap.commands()[-1] == "D,0,0"


def test_after_quit_the_last_command_on_the_wire_is_a_stop(wired):
    robot, tap = wired
    TeleopApp(robot, ScriptedKeys.at_stages({0: "i", 4: "ctrl-c"})).run(max_stages=50)
    robot.close()
    assert tap.commands()[-1] == "D,0,0"
    assert "D,5,5" in tap.commands()


def test_dead_man_stops_the_robot_after_the_timeout_without_keys(wired):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({2: "i", 20: "o", 30: "ctrl-c"})
    app = TeleopApp(robot, keys, deadman=0.35, rate_hz=10)
    app.run(max_stages=100)
    actions = stage_actions(tap)
    # 10 Hz: the key at t = 0.2 s drives the stages at 0.2, 0.3, 0.4 and 0.5 s;
    # at 0.6 s no key came for 0.4 s >= 0.35 s.
    assert actions[2:6] == ["D,5,5"] * 4 and actions[6:20] == ["D,0,0"] * 14
    assert actions[20:24] == ["D,5,3"] * 4 and actions[24:30] == ["D,0,0"] * 6


def test_without_dead_man_a_key_latches_for_good(wired):
    robot, tap = wired
    TeleopApp(robot, ScriptedKeys.at_stages({1: "l", 60: "ctrl-c"})).run(max_stages=100)
    assert stage_actions(tap)[1:60] == ["D,3,-3"] * 59


def test_r_records_a_demonstration_with_the_marks_toggled_by_number_keys(wired, tmp_path):
    robot, tap = wired
    keys = ScriptedKeys.at_stages(
        {1: "i", 3: "r", 5: "1", 8: ["2", "1"], 10: "l", 12: "r", 14: "ctrl-c"}
    )
    app = TeleopApp(
        robot, keys, record_dir=tmp_path, skills=["load", "corridor"], metadata={"teacher": "test"}
    )
    result = app.run(max_stages=100)
    assert len(result.recordings) == 1
    recording = open_recording(result.recordings[0])
    assert not recording.truncated
    stages = recording.stages
    assert [s.k for s in stages] == list(range(9))  # stages 3..11, renumbered
    assert stages[0].t == 0.0 and stages[-1].t == pytest.approx(0.8, abs=0.02)
    assert [s.action for s in stages] == [(5, 5)] * 7 + [(3, -3)] * 2
    assert [sorted(s.marks) for s in stages] == ([[]] * 2 + [["load"]] * 3 + [["corridor"]] * 4)
    header = recording.header
    assert header.skill is None and header.port == URL and header.rate_hz == 10.0
    assert header.robot is not None and set(header.robot) == {"bios", "protocol"}
    assert recording.discretizer.actions == DEFAULT_ACTIONS
    assert header.metadata["teacher"] == "test"
    assert header.metadata["skills"] == ["load", "corridor"]
    assert KeyMap.from_dict(header.metadata["keymap"]) == KeyMap.default()


def test_several_recordings_and_the_skill_of_each_file(wired, tmp_path):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({1: "r", 4: "r", 5: "s", 6: "r", 9: ["r", "ctrl-c"]})
    app = TeleopApp(robot, keys, record_dir=tmp_path, skill="load", skills=["load", "unload"])
    result = app.run(max_stages=100)
    first, second = (open_recording(p) for p in result.recordings)
    assert first.header.skill == "load" and len(first) == 3
    assert second.header.skill == "unload" and len(second) == 3
    assert result.recordings[0].name.startswith("load-")
    assert result.recordings[1].name.startswith("unload-")


def test_a_recording_open_at_quit_is_closed_and_complete(wired, tmp_path):
    robot, tap = wired
    keys = ScriptedKeys.at_stages({0: "r", 6: "ctrl-c"})
    result = TeleopApp(robot, keys, record_dir=tmp_path).run(max_stages=100)
    recording = open_recording(result.recordings[0])
    assert len(recording) == 6 and not recording.truncated


def test_r_without_a_record_directory_says_how_to_record(wired):
    robot, tap = wired
    app = TeleopApp(robot, ScriptedKeys.at_stages({1: "r"}))
    app.run(max_stages=3)
    assert "--record DIR" in app.snapshot().message and app.recording is None


def test_a_recording_that_cannot_start_is_reported_and_driving_goes_on(wired, tmp_path):
    robot, tap = wired
    blocked = tmp_path / "not-a-dir"
    blocked.write_text("")
    app = TeleopApp(robot, ScriptedKeys.at_stages({1: "i", 2: "r"}), record_dir=blocked)
    app.run(max_stages=5)
    assert app.recording is None and app.result.recordings == []
    assert app.message.startswith("cannot record: cannot record to ")
    assert stage_actions(tap)[1:5] == ["D,5,5"] * 4


def test_the_teacher_s_hands_load_and_unload_the_cylinder_on_sim(wired):
    robot, tap = wired
    world = robot.port.simulator.world
    cylinder = world.cylinders[0]
    # Face the cylinder from 10 mm away (north of the robot).
    world.place_robot((cylinder.x, cylinder.y - cylinder.radius - 35.0 - 10.0, math.pi / 2))
    app = TeleopApp(robot, ScriptedKeys.at_stages({1: "L", 3: "L"}))
    app.run(max_stages=2)
    assert world.carrying and app.snapshot().message == "teacher: cylinder loaded onto the robot"
    assert app.snapshot().carrying is True
    app.run(max_stages=2)
    assert app.snapshot().message == "teacher: already carrying a cylinder"


def test_load_far_from_any_cylinder_says_so_and_changes_nothing(wired):
    robot, tap = wired
    app = TeleopApp(robot, ScriptedKeys.at_stages({1: "L", 2: "U"}))
    app.run(max_stages=2)
    assert "no cylinder within reach" in app.message
    app.run(max_stages=1)
    assert app.message == "teacher: not carrying a cylinder"
    assert not robot.port.simulator.world.carrying


def test_the_teacher_s_hands_need_the_simulated_world():
    url = "sim://?arena=none&realtime=0"
    with Khepera(url) as robot:
        app = TeleopApp(robot, ScriptedKeys.at_stages({1: "L"}))
        app.run(max_stages=3)
        assert "only on the simulated robot" in app.message
        assert app.snapshot().world_map is None


def test_the_snapshot_shows_the_live_state(wired, tmp_path):
    robot, tap = wired
    shown = []

    class Display:
        def show(self, snapshot, force=False):
            shown.append(snapshot)

    keys = ScriptedKeys.at_stages({1: "i", 2: "r", 3: "1"})
    app = TeleopApp(
        robot,
        keys,
        record_dir=tmp_path,
        skills=["load"],
        display=Display(),
        snapshot_type=HudSnapshot,
    )
    app.run(max_stages=6)
    last = shown[-1]
    assert isinstance(last, HudSnapshot)
    assert last.k == 5 and last.action == (5, 5) and last.action_symbol == "u:5,5"
    assert last.proximity == app.last_stage.proximity and len(last.levels) == 8
    assert last.recording is not None and last.recording.stages == 4
    assert last.marks == {"load"} and last.rate_hz == pytest.approx(10.0, rel=0.05)
    assert last.world_map is not None and "#" in last.world_map
    # The application's HUD renders what the app built with its snapshot type.
    text = " ".join(render_text(last).split())  # (the long path wraps in its column)
    assert "REC " in text and "4 stages" in text and "1:load[X]" in text


def test_without_a_snapshot_type_the_snapshot_has_the_same_fields(wired):
    robot, _ = wired
    app = TeleopApp(robot, ScriptedKeys.at_stages({1: "i"}))
    app.run(max_stages=3)
    plain = vars(app.snapshot())
    # Every field of the HUD's snapshot (``app`` is "teleop" by default).
    assert set(plain) | {"app"} == set(HudSnapshot.__dataclass_fields__)
    assert render_text(HudSnapshot(**plain)).count("wheels +5,+5") == 1


class FakeRecognizer:
    def __init__(self):
        self.stages: list[Stage] = []
        self.closed = False

    def on_stage(self, stage):
        self.stages.append(stage)

    def close(self):
        self.closed = True

    def lambdas(self):
        return {"load": 0.25, "unload": 0.75}


def test_a_recognizer_is_fed_every_stage_and_its_lambdas_reach_the_hud(wired):
    robot, tap = wired
    recognizer = FakeRecognizer()
    app = TeleopApp(robot, ScriptedKeys([]), recognizer=recognizer)
    app.run(max_stages=7)
    assert [s.k for s in recognizer.stages] == list(range(7)) and recognizer.closed
    assert app.snapshot().lambdas == {"load": 0.25, "unload": 0.75}


# -- every other way out stops the motors ----------------------------------------


class FailingKeys(ScriptedKeys):
    """Drives, then the keyboard fails (the terminal went away)."""

    def poll(self, timeout):
        if self.polls == 5:
            raise KheperaError("the terminal closed (end of input).")
        return super().poll(timeout)


def test_an_error_mid_drive_stops_the_motors_and_propagates(wired):
    robot, tap = wired
    with pytest.raises(KheperaError, match="terminal closed"):
        TeleopApp(robot, FailingKeys([(1, "i")])).run(100)
    assert "D,5,5" in drive_commands(tap) and drive_commands(tap)[-1] == "D,0,0"


def test_the_watchdog_stops_the_motors_when_a_stage_stalls(wired):
    robot, tap = wired

    class StallingDisplay:
        def show(self, snapshot, force=False):
            if snapshot.k == 4:
                time.sleep(30)  # a hung consumer; the watchdog interrupts it

    app = TeleopApp(
        robot, ScriptedKeys.at_stages({1: "i"}), display=StallingDisplay(), stall_limit=0.2
    )
    with pytest.raises(LoopStalled, match="no stage completed within 0.2 s"):
        app.run(max_stages=100)
    assert app.watchdog.fired
    assert drive_commands(tap)[-1] == "D,0,0"
    assert stage_actions(tap) == ["D,0,0"] + ["D,5,5"] * 4


def test_sigterm_stops_the_motors_at_once_and_unwinds(wired):
    robot, tap = wired

    class KillingDisplay:
        def show(self, snapshot, force=False):
            if snapshot.k == 3:
                os.kill(os.getpid(), signal.SIGTERM)

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as exited:
        with SignalGuard() as guard:
            guard.on_signal.append(lambda: tap.write(b"D,0,0\r"))
            TeleopApp(robot, ScriptedKeys.at_stages({1: "i"}), display=KillingDisplay()).run(100)
    assert exited.value.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before
    commands = tap.commands()
    assert commands[commands.index("D,5,5") :].count("D,5,5") == 3
    assert drive_commands(tap)[-1] == "D,0,0"


def test_a_second_signal_during_shutdown_is_ignored():
    with pytest.raises(SystemExit):
        with SignalGuard([signal.SIGUSR1]) as guard:
            calls = []
            guard.on_signal.append(lambda: calls.append(1))
            try:
                os.kill(os.getpid(), signal.SIGUSR1)
            finally:
                os.kill(os.getpid(), signal.SIGUSR1)  # cleaning up: must not raise again
    assert calls == [1]


def test_khepera_teleop_without_a_terminal_is_one_sentence_and_exit_1(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "khepera", "teleop"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert lines == [
        "khepera teleop: standard input is not a terminal; khepera teleop reads "
        "single key presses, so run it in a terminal (not from a pipe or a file)."
    ]


def test_khepera_teleop_with_a_bad_key_map_names_the_file(tmp_path):
    keymap = tmp_path / "keys.json"
    keymap.write_text('{"levels": [{"i": [5, 900]}]}')
    done = subprocess.run(
        [sys.executable, "-m", "khepera", "teleop", "--keymap", str(keymap)],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 1
    assert done.stderr.strip() == (
        f"khepera teleop: key map {keymap}: levels[0].i: speed 900 "
        "is outside -127..127 pulses per 10 ms."
    )


# -- a real recognition model, trained on demonstrations recorded here -------------


def record_demonstrations(tmp_path) -> list:
    """Two short demonstrations recorded with the app: "ahead" and "spin"."""
    paths = []
    with Khepera(URL) as robot:
        for skill, key in (("ahead", "i"), ("spin", "l")):
            keys = ScriptedKeys.at_stages({0: [key, "r"], 30: ["r", "ctrl-c"]})
            app = TeleopApp(robot, keys, record_dir=tmp_path, skill=skill)
            paths += app.run(max_stages=100).recordings
    return [open_recording(path) for path in paths]


def test_a_model_trained_on_teleop_recordings_shows_normalized_lambdas_live(tmp_path):
    from khepera.app.commands.teleop import load_recognizer
    from khepera.app.recognition import train_model

    ahead, spin = record_demonstrations(tmp_path)
    model = train_model({"ahead": [ahead], "spin": [spin]}, methods=("psle", "pslh"))
    model_path = tmp_path / "model.json"
    model.save(model_path)
    recognizer = load_recognizer(str(model_path))
    with Khepera(URL) as robot:
        app = TeleopApp(robot, ScriptedKeys.at_stages({0: "l"}), recognizer=recognizer)
        app.run(max_stages=30)
        lambdas = app.snapshot().lambdas
    assert set(lambdas) == {"ahead", "spin"}
    assert sum(lambdas.values()) == pytest.approx(1.0)
    assert lambdas["spin"] > lambdas["ahead"]  # spinning, as the "spin" demonstration did


def test_a_key_map_with_actions_the_model_cannot_name_is_refused(tmp_path):
    from khepera.app.recognition import train_model

    ahead, spin = record_demonstrations(tmp_path)
    recognizer = train_model({"ahead": [ahead], "spin": [spin]}, methods=("psle",)).live()
    faster = KeyMap.from_dict({"levels": [{"i": [5, 5], "k": [0, 0]}, {"i": [9, 9], "k": [0, 0]}]})
    with Khepera(URL) as robot:
        with pytest.raises(ModelError, match=r"\[\[9, 9\]\] are not in its action set"):
            TeleopApp(robot, ScriptedKeys([]), faster, recognizer=recognizer)
