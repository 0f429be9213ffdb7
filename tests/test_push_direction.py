"""``PushDirection``: every form a user or a file gives becomes one unit vector in the
table plane, and every bad one is a one-line ``ConfigError``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dexnoma.errors import ConfigError
from dexnoma.generative.sampling import direction_angle
from dexnoma.planning.world import table_direction
from dexnoma.types import PushDirection, push_direction


@pytest.mark.parametrize(
    "value", ["3,4", "3,4,0", (3, 4), (3.0, 4.0, 0.0), np.array([3.0, 4.0]), [[3, 4, 0]]]
)
def test_forms_give_the_same_unit_direction(value):
    d = PushDirection.of(value)
    assert (d.x, d.y) == pytest.approx((0.6, 0.8))
    assert PushDirection.of(d) is d
    np.testing.assert_allclose(d.vector, [0.6, 0.8, 0.0])
    assert d.angle == pytest.approx(math.atan2(4, 3))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("1,0,1", "table plane"),
        ("a,b", "not numbers"),
        ("1", "2 values"),
        ((0, 0), "non-zero"),
        ((float("nan"), 1.0), "finite"),
        ((1, 2, 0, 0), "2 values"),
        ("", "not numbers"),
    ],
)
def test_bad_directions(value, message):
    with pytest.raises(ConfigError, match=message):
        PushDirection.of(value)


def test_every_caller_agrees():
    value = "-1,1"
    expected = np.array([-1.0, 1.0, 0.0]) / math.sqrt(2)
    np.testing.assert_allclose(push_direction(value), expected)
    np.testing.assert_allclose(table_direction(value), expected)
    assert direction_angle(value) == pytest.approx(3 * math.pi / 4)
    with pytest.raises(ConfigError):
        direction_angle((0.0, 0.0))  # no longer a silent angle of 0
