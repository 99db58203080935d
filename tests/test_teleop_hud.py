"""The HUD (khepera/app/hud.py) is a pure function of a snapshot: what a person
reads on screen."""

from __future__ import annotations

from khepera.app.hud import HudSnapshot, bar, render_text
from teleop.app import RecordingState
from teleop.keymap import KeyMap

MAP = "#######\n#  o  #\n#  ^  #\n#######"


def snapshot(**changes) -> HudSnapshot:
    values = dict(
        port="sim://?arena=ltu",
        k=42,
        t=4.2,
        proximity=(0, 150, 199, 200, 449, 450, 1023, 7),
        levels=(0, 0, 0, 1, 1, 2, 2, 0),
        action=(5, 3),
        action_symbol="u:5,3",
        drive_key="o",
        rate_hz=9.8,
        target_hz=10.0,
        retries=2,
        timeouts=1,
        skills=("load", "corridor", "unload"),
        marks=frozenset({"corridor"}),
        help_lines=tuple(KeyMap.default().help_lines()),
    )
    values.update(changes)
    return HudSnapshot(**values)


def rows_of_sensors(text: str) -> list[str]:
    return [line for line in text.splitlines() if line[:1].isdigit() and "[" in line]


def test_each_sensor_shows_its_value_a_bar_and_its_level():
    rows = rows_of_sensors(render_text(snapshot(help_lines=())))
    assert len(rows) == 8
    expected = [
        ("0", "far"),
        ("150", "far"),
        ("199", "far"),
        ("200", "medium"),
        ("449", "medium"),
        ("450", "close"),
        ("1023", "close"),
        ("7", "far"),
    ]
    for row, (value, level) in zip(rows, expected):
        assert f" {value} " in row and row.rstrip().split()[-1] == level
    assert "[" + "=" * 24 + "]" in rows[6]  # 1023: a full bar
    assert "[" + " " * 24 + "]" in rows[0]  # 0: an empty one


def test_bar_fills_in_proportion_and_clamps():
    assert bar(0.5, 10) == "[=====     ]"
    assert bar(2.0, 4) == "[====]" and bar(-1, 4) == "[    ]"


def test_action_speeds_rate_and_driver_statistics_are_shown():
    text = render_text(snapshot())
    assert "u:5,3" in text and "wheels +5,+3 (key o)" in text
    assert "stage 42" in text and "rate 9.8/10 Hz" in text
    assert "retries 2" in text and "timeouts 1" in text


def test_marks_show_which_skills_are_on():
    text = render_text(snapshot())
    assert "1:load[ ]" in text and "2:corridor[X]" in text and "3:unload[ ]" in text


def test_recording_state_shows_file_stages_and_duration():
    text = render_text(
        snapshot(
            record_dir="demos", recording=RecordingState("demos/load-01.jsonl", 37, 3.6, "load")
        )
    )
    assert "REC demos/load-01.jsonl  37 stages  3.6 s  skill load" in text
    idle = render_text(snapshot(record_dir="demos", recordings_done=2))
    assert "not recording (r: record to demos" in idle and "2 saved" in idle
    assert "no --record DIR" in render_text(snapshot())


def test_lambda_bars_appear_with_a_recognizer_and_a_note_without():
    text = render_text(snapshot(lambdas={"load": 0.75, "corridor": 0.25, "unload": 0.0}))
    assert "lambda" in text
    line = next(line for line in text.splitlines() if line.startswith("load "))
    assert "0.75" in line and "[" + "=" * 22 + " " * 8 + "]" in line
    assert "lambda" not in render_text(snapshot())
    assert "no model loaded" in render_text(snapshot(model_note="no model loaded"))


def test_the_world_map_and_the_key_map_are_shown():
    text = render_text(snapshot(world_map=MAP, carrying=True))
    assert "world (sim)" in text and "#  ^  #" in text and "cylinder on the robot" in text
    assert "Ctrl-C: quit" in text and "world (sim)" not in render_text(snapshot())


def test_before_the_first_stage_nothing_is_invented():
    text = render_text(snapshot(k=None, proximity=None, levels=None, help_lines=()))
    rows = rows_of_sensors(text)
    assert len(rows) == 8 and all(row.rstrip().endswith("-") for row in rows)
    assert "stage -" in text


def test_the_hud_fits_a_120_by_40_terminal():
    text = render_text(
        snapshot(
            world_map="\n".join(["#" * 40] * 18),
            record_dir="d",
            recording=RecordingState("rec/task-20261213-013725-01.jsonl", 1, 0.1),
            lambdas={"load": 1.0, "corridor": 0.0, "unload": 0.0},
            message="saved",
        ),
        width=120,
    )
    lines = text.rstrip("\n").splitlines()
    assert len(lines) <= 40 and max(len(line) for line in lines) <= 120
    assert "…" not in text  # nothing squeezed into ellipses
    idle = render_text(
        snapshot(
            record_dir="rec",
            help_lines=tuple(KeyMap.default().help_lines()),
            world_map="\n".join(["#" * 40] * 18),
        ),
        width=120,
    )
    assert "…" not in idle and "not recording (r: record to rec" in idle


def test_the_hud_says_when_strict_reading_is_off_and_only_then():
    off = render_text(
        snapshot(
            strict_note="strict reading OFF: a strict stage would take up "
            "to 120 ms, more than the 100 ms stage at 9600 "
            "baud"
        )
    )
    assert "strict reading OFF" in off
    assert "strict reading off" in render_text(snapshot(strict_note="strict reading off"))
    on = render_text(
        snapshot(
            strict_note="strict reading on: a strict stage takes at most 40 ms of the 100 ms stage"
        )
    )
    assert "strict reading" not in on


def test_teleop_takes_the_port_options_of_every_command():
    """teleop takes --baud and --strict/--no-strict like every command that
    opens a port; neither flag means strict by the stage rate (None)."""
    from khepera.app import cli

    parser = cli.build_parser()
    for argv, expected in (
        (["teleop"], (38400, None)),
        (["teleop", "--no-strict", "--baud", "9600"], (9600, False)),
        (["teleop", "--strict"], (38400, True)),
    ):
        args = parser.parse_args(argv)
        assert (args.baud, args.strict) == expected
