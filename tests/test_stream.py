"""The sensor-motor loop against the simulated robot in virtual time."""

from __future__ import annotations

import itertools

import pytest

from khepera.errors import ConfigError
from khepera.events import DEFAULT_ACTIONS
from khepera.recording import Recorder, open_recording
from khepera.robot import Khepera
from khepera.stream import (ConstantController, ScriptedController, SensorMotorLoop,
                            StageLog, StreamError, replay)

VIRTUAL = "sim://?realtime=0&arena=ltu&seed=7"


class Wiretap:
    """Wraps a port and keeps every byte the host wrote."""

    def __init__(self, port):
        self._port = port
        self.written = bytearray()

    def write(self, data):
        self.written += data
        return self._port.write(data)

    def __getattr__(self, name):
        return getattr(self._port, name)

    def __setattr__(self, name, value):
        if name in ("_port", "written"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._port, name, value)

    def commands(self) -> list[bytes]:
        return [c for c in bytes(self.written).split(b"\r") if c]


def cycling_actions():
    pairs = [tuple(pair) for pair in DEFAULT_ACTIONS.to_dict()["pairs"]]
    return itertools.cycle(pairs)


class CyclingController:
    """Changes the action every 7 stages and marks alternating skills."""

    def __init__(self):
        self._actions = cycling_actions()
        self._action = next(self._actions)
        self._k = 0

    def next_action(self, last):
        if self._k % 7 == 0:
            self._action = next(self._actions)
        self._k += 1
        return self._action

    def marks(self):
        return frozenset({"a"} if (self._k // 50) % 2 else {"b"})


def test_ten_thousand_stages_in_virtual_time_match_the_recording(tmp_path):
    path = tmp_path / "run.jsonl"
    with Khepera(VIRTUAL) as robot:
        log = StageLog()
        recorder = Recorder(path, port=VIRTUAL, rate_hz=10.0, metadata={"test": True})
        loop = SensorMotorLoop(robot, CyclingController(), rate_hz=10.0,
                               readings=("H", "E"), subscribers=[log, recorder])
        stats = loop.run(10_000)
        simulated = robot.clock.now()

    assert stats.stages == 10_000
    assert stats.overruns == 0
    assert log.closed
    assert [s.k for s in log.stages] == list(range(10_000))
    # One stage per 0.1 s of robot time: stage k is observed within its own period.
    for stage in log.stages:
        assert stage.k * 0.1 <= stage.t < (stage.k + 1) * 0.1
    assert 999.9 <= stats.elapsed <= 1000.0 + 0.1
    assert simulated >= 999.9
    # Encoders integrate the commanded motion: between two stages that both
    # command (5, 5), 0.1 s apart, each wheel turns 5 pulses per 10 ms.
    # (The stage before a also commands it, so no speed change is in between.)
    steps = [(b.position[0] - a.position[0], b.position[1] - a.position[1])
             for before, a, b in zip(log.stages[:60], log.stages[1:60], log.stages[2:60])
             if before.action == a.action == b.action == (5, 5)]
    assert steps and all(abs(dl - 50) <= 2 and abs(dr - 50) <= 2 for dl, dr in steps)

    recording = open_recording(path)
    assert not recording.truncated
    assert recording.stages == tuple(log.stages)
    assert {"a", "b"} == set().union(*(s.marks for s in recording.stages))


def test_each_stage_is_one_pipelined_batch_on_the_wire():
    with Khepera(VIRTUAL) as robot:
        tap = Wiretap(robot.port)
        robot.port = tap
        loop = SensorMotorLoop(robot, ScriptedController([(5, 5), (3, -3), (0, 0)]),
                               readings=("O",))
        loop.run()
        commands = tap.commands()
    assert commands[:9] == [b"D,5,5", b"N", b"O", b"D,3,-3", b"N", b"O", b"D,0,0", b"N", b"O"]
    assert loop.stats.stop_reason == "the controller finished"


def test_stage_bytes_bound_counts_commands_and_longest_replies():
    with Khepera(VIRTUAL) as robot:
        loop = SensorMotorLoop(robot)
        sent, received = loop.stage_bytes()
    assert sent == len(b"D,-127,-127\r") + len(b"N\r")
    assert received == len(b"d\r\n") + len(b"n" + b",1023" * 8 + b"\r\n")


def test_overruns_are_counted_and_ticks_skipped_not_burst():
    with Khepera(VIRTUAL) as robot:
        seen = []
        # 1000 Hz cannot be met at 38400 baud (a stage needs ~50 bytes = ~14 ms).
        loop = SensorMotorLoop(robot, ConstantController((0, 0)), rate_hz=1000.0,
                               on_overrun=lambda k, took: seen.append((k, took)))
        stats = loop.run(20)
    assert stats.overruns == 20 == len(seen)
    assert stats.skipped_ticks > 0
    assert all(took > 0.001 for _, took in seen)


def test_driver_failure_stops_motors_closes_subscribers_and_raises_one_error():
    with Khepera("sim://?realtime=0&faults=disconnect@2.05", timeout=0.2, retries=1) as robot:
        tap = Wiretap(robot.port)
        robot.port = tap
        log = StageLog()
        loop = SensorMotorLoop(robot, ConstantController((5, 5)), subscribers=[log])
        with pytest.raises(StreamError, match="stage"):
            loop.run(100)
    assert log.closed
    assert 15 <= len(log.stages) <= 25
    # Everything recorded before the fault is kept, in order.
    assert [s.k for s in log.stages] == list(range(len(log.stages)))


def test_failure_after_motion_sends_stop_when_the_port_allows(monkeypatch):
    with Khepera(VIRTUAL) as robot:
        tap = Wiretap(robot.port)
        robot.port = tap

        class Exploding:
            def __init__(self):
                self.closed = False

            def on_stage(self, stage):
                if stage.k == 3:
                    raise RuntimeError("subscriber bug")

            def close(self):
                self.closed = True

        bad = Exploding()
        loop = SensorMotorLoop(robot, ConstantController((5, 5)), subscribers=[bad])
        with pytest.raises(RuntimeError, match="subscriber bug"):
            loop.run(10)
        assert bad.closed
        assert tap.commands()[-1] == b"D,0,0"


def test_bad_settings_are_refused_in_one_sentence():
    with Khepera(VIRTUAL) as robot:
        with pytest.raises(ConfigError, match="stage rate"):
            SensorMotorLoop(robot, rate_hz=0)
        with pytest.raises(ConfigError, match="unknown reading 'X'"):
            SensorMotorLoop(robot, readings=("X",))


def test_replay_feeds_subscribers_like_a_live_stream(tmp_path):
    path = tmp_path / "run.jsonl"
    with Khepera(VIRTUAL) as robot:
        recorder = Recorder(path, port=VIRTUAL, rate_hz=10.0)
        SensorMotorLoop(robot, CyclingController(), subscribers=[recorder]).run(200)
    recording = open_recording(path)
    log = StageLog()
    assert replay(recording.stages, [log]) == 200
    assert log.closed and tuple(log.stages) == recording.stages


def test_replaying_actions_on_the_same_seed_reproduces_the_observations(tmp_path):
    def run(controller, stages=None):
        with Khepera(VIRTUAL) as robot:
            log = StageLog()
            SensorMotorLoop(robot, controller, subscribers=[log]).run(stages)
            return log.stages

    original = run(CyclingController(), 300)
    again = run(ScriptedController([s.action for s in original]))
    assert [s.proximity for s in again] == [s.proximity for s in original]
