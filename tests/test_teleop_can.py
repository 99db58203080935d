"""``khepera teleop --can``: the keyboard's stages go out on the CAN bus."""

from __future__ import annotations

import argparse
import uuid

import pytest

can = pytest.importorskip("can", reason="python-can is not installed (the 'can' extra)")

from khepera.canbus import CanStageSource, FrameLayout  # noqa: E402
from khepera.app.commands.teleop import _can_publisher  # noqa: E402
from khepera.robot import Khepera  # noqa: E402
from teleop.app import TeleopApp  # noqa: E402
from teleop.keys import ScriptedKeys  # noqa: E402

SKILLS = ("load", "corridor", "unload")


def test_teleop_publishes_every_stage_it_drives_on_the_bus():
    channel = f"teleop-{uuid.uuid4().hex[:8]}"
    receiver = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    args = argparse.Namespace(
        can=f"virtual:{channel}", can_base=0x180, can_fd=False, skills=list(SKILLS)
    )
    publisher = _can_publisher(args, recognizer=None)
    try:
        with Khepera("sim://?realtime=0&arena=ltu&seed=2") as robot:
            keys = ScriptedKeys.at_stages({2: "i", 5: "1", 12: "l", 20: "k", 25: "ctrl-c"})
            app = TeleopApp(robot, keys, skills=SKILLS)
            app.loop.subscribe(publisher)
            app.run()
            sent = list(range(app.last_stage.k + 1))
        received = list(
            CanStageSource(
                receiver, FrameLayout(skills=SKILLS), max_stages=len(sent), idle_timeout=0.5
            )
        )
    finally:
        receiver.shutdown()
    stages = [r.stage if hasattr(r, "stage") else r for r in received]
    assert [s.k for s in stages] == sent
    actions = [s.action for s in stages]
    assert (5, 5) in actions and (3, -3) in actions and actions[-1] == (0, 0)
    assert any("load" in s.marks for s in stages)


def test_without_can_there_is_no_publisher():
    assert _can_publisher(argparse.Namespace(can=None), recognizer=None) is None
