"""What ``--help`` promises: every --direction names its frame and both accepted forms,
and ``view`` lists every kind of input it opens."""

from __future__ import annotations

import re

import pytest

from dexnoma.cli import build_parser


def _help(command: str) -> str:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return re.sub(r"\s+", " ", sub.format_help())


@pytest.mark.parametrize(
    ("command", "frame"),
    [
        ("synthesize", "object frame"),
        ("sample", "object frame"),
        ("validate", "object frame"),
        ("push", "world (table) frame"),
    ],
)
def test_direction_help_names_frame_and_forms(command, frame):
    text = _help(command)
    direction = text[text.rindex("--direction DIRECTION") :]
    assert frame in direction[:300]
    assert "X,Y or X,Y,0" in direction[:300]


def test_view_help_lists_every_input_kind():
    from dexnoma.viz.viewer_inputs import detect_kind  # noqa: F401  (registers the kinds)
    from dexnoma.viz.viewer_kinds import KINDS

    words = {
        "mesh": "mesh",
        "poses": "pose file",
        "shard": "dataset shard",
        "dataset": "dataset folder",
        "push_result": "push result folder",
    }
    assert set(KINDS) == set(words)  # a new kind needs its words here and in the help
    text = _help("view")
    for kind, word in words.items():
        assert word in text, kind
