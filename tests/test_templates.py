"""Templates lambda' from the marks (the paper's Figure 3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from khepera.errors import ConfigError, RecordingError
from khepera.recording import Recorder, open_recording
from khepera.stage import Stage
from khepera.templates import template
from test_recording_strategies import SKILLS, stage_lists


def _stages(*marks):
    return [Stage(k, k * 0.1, (0, 0), (0,) * 8, marks=frozenset(m)) for k, m in enumerate(marks)]


@settings(max_examples=50)
@given(stage_lists(marks=st.sampled_from(SKILLS)), st.sampled_from(["uniform", "carry", "exclude"]))
def test_every_marked_stage_sums_to_one_split_evenly(stages, unmarked):
    lam = template(stages, SKILLS, unmarked=unmarked)
    assert lam.shape == (len(stages), len(SKILLS))
    for stage, row in zip(stages, lam):
        if stage.marks:
            assert row.sum() == pytest.approx(1.0)
            for skill, value in zip(SKILLS, row):
                assert value == pytest.approx(1 / len(stage.marks) if skill in stage.marks else 0.0)


def test_a_load_transport_unload_run_like_figure_3():
    stages = _stages(
        {"load"}, {"load"}, {"load", "corridor"}, {"corridor"}, {"corridor", "unload"}, {"unload"}
    )
    assert template(stages, SKILLS).tolist() == [
        [1, 0, 0],
        [1, 0, 0],
        [0.5, 0.5, 0],
        [0, 1, 0],
        [0, 0.5, 0.5],
        [0, 0, 1],
    ]


def test_three_overlapping_marks_get_a_third_each():
    row = template(_stages({"load", "corridor", "unload"}), SKILLS)[0]
    assert row == pytest.approx([1 / 3] * 3)


def test_unmarked_stages_follow_the_chosen_policy():
    stages = _stages(set(), {"load"}, set(), {"corridor", "unload"}, set())
    third = [1 / 3] * 3
    uniform = template(stages, SKILLS)
    np.testing.assert_allclose(uniform, [third, [1, 0, 0], third, [0, 0.5, 0.5], third])
    carried = template(stages, SKILLS, unmarked="carry")
    np.testing.assert_allclose(carried, [third, [1, 0, 0], [1, 0, 0], [0, 0.5, 0.5], [0, 0.5, 0.5]])
    excluded = template(stages, SKILLS, unmarked="exclude")
    assert np.isnan(excluded[[0, 2, 4]]).all() and not np.isnan(excluded[[1, 3]]).any()


def test_columns_follow_the_order_of_the_skills_given():
    stages = _stages({"unload"})
    assert template(stages, ["unload", "load"]).tolist() == [[1, 0]]
    assert template(stages, ["load", "unload"]).tolist() == [[0, 1]]


def test_a_recording_gives_the_template_of_its_stages(tmp_path):
    stages = _stages({"load"}, set(), {"load", "corridor"})
    with Recorder(tmp_path / "r.jsonl", port="sim://", rate_hz=10) as recorder:
        for stage in stages:
            recorder.on_stage(stage)
    recording = open_recording(tmp_path / "r.jsonl")
    assert np.array_equal(template(recording, SKILLS), template(stages, SKILLS))


def test_no_stages_give_an_empty_template():
    assert template([], SKILLS).shape == (0, 3)


def test_a_mark_that_is_not_a_skill_is_an_error_not_dropped():
    with pytest.raises(RecordingError, match=r"stage k=1 is marked 'laod'"):
        template(_stages({"load"}, {"laod"}), SKILLS)


@pytest.mark.parametrize(
    "skills, fragment",
    [
        ([], "empty"),
        ("load", "not a list"),
        (["load", "load"], "twice"),
        (["load", ""], "''"),
    ],
)
def test_bad_skill_lists_are_config_errors(skills, fragment):
    with pytest.raises(ConfigError, match=fragment):
        template(_stages({"load"}), skills)


def test_an_unknown_unmarked_policy_is_a_config_error():
    with pytest.raises(ConfigError, match="'zero' is not one of uniform, carry, exclude"):
        template(_stages(set()), SKILLS, unmarked="zero")
