"""The unchanged-reading counter that the rest detector and the UKF's load hold share."""

from __future__ import annotations

import numpy as np

from etcgen.model.sensor import UnchangedReading


def test_rests_after_n_unchanged_readings_and_restarts_on_a_change() -> None:
    c = UnchangedReading(3)
    c.reset(20.0)
    assert [c.rests(20.0) for _ in range(4)] == [False, False, True, True]
    assert not c.rests(20.11)  # a new reading starts the count again
    assert [c.rests(20.11) for _ in range(3)] == [False, False, True]
    assert c.count == 3  # capped at n


def test_readings_equal_in_float32_count_as_unchanged() -> None:
    """The generated C code compares its float argument, so a difference below float32's
    resolution at that angle is no change."""
    c = UnchangedReading(1)
    c.reset(45.0)
    y = 45.0 + 1e-7  # below half a float32 ulp at 45 (about 1.9e-6)
    assert np.float32(y) == np.float32(45.0)
    assert c.rests(y)


def test_counter_off_never_rests_and_keeps_no_state() -> None:
    for n in (0, -2):
        c = UnchangedReading(n)
        c.reset(30.0)
        assert not any(c.rests(30.0) for _ in range(5))
        assert (c.meas, c.count) == (30.0, 0)
        assert not c.rests(31.0)
        assert c.meas == 30.0  # the off counter does not even follow the reading
