"""The controller steps on incoming states on a fixed sim-time grid (issue 14)."""

import pytest

from hmppi_ros.ros.validation import StepGrid


def stepped(grid, stamps):
    """Return the stamps the grid steps on."""
    return [t for t in stamps if grid.due(t)]


def test_500_hz_on_1_khz_states_steps_every_second_one():
    stamps = [0.001 * i for i in range(1, 21)]
    got = stepped(StepGrid(1 / 500), stamps)
    assert got == pytest.approx([0.001 * i for i in range(1, 21, 2)])


def test_200_hz_on_1_khz_states_steps_every_fifth_one():
    stamps = [0.001 * i for i in range(0, 30)]
    got = stepped(StepGrid(1 / 200), stamps)
    assert got == pytest.approx([0.0, 0.005, 0.010, 0.015, 0.020, 0.025])


def test_1_khz_steps_on_every_state_despite_stamp_rounding():
    # Stamps a few ns off the ms grid, as integer-nanosecond stamps come out in float s.
    stamps = [0.001 * i + (3e-9 if i % 2 else -3e-9) for i in range(1, 11)]
    assert len(stepped(StepGrid(1 / 1000), stamps)) == 10


def test_a_gap_restarts_the_grid_at_the_late_state_without_catching_up():
    grid = StepGrid(0.002)
    assert stepped(grid, [0.000, 0.001, 0.002]) == [0.000, 0.002]
    # States 3..8 ms were dropped: 9 ms steps once, then the grid continues from it.
    assert stepped(grid, [0.009, 0.010, 0.011, 0.012, 0.013]) == [0.009, 0.011, 0.013]


def test_a_late_state_inside_one_period_keeps_the_grid():
    grid = StepGrid(0.002)
    # 2 ms was dropped, 3 ms steps; the grid stays at 2 ms + k * 2 ms, so 4 ms is due too.
    assert stepped(grid, [0.000, 0.003, 0.004, 0.005, 0.006]) == [0.000, 0.003, 0.004, 0.006]


def test_reset_makes_the_next_state_due_after_a_clock_jump_back():
    grid = StepGrid(0.002)
    assert stepped(grid, [5.000, 5.001]) == [5.000]
    grid.reset()
    assert stepped(grid, [0.001, 0.002, 0.003]) == [0.001, 0.003]


@pytest.mark.parametrize('period, slack', [(0.0, 0.25), (-1.0, 0.25), (0.002, 1.0)])
def test_bad_settings_are_refused_with_the_values(period, slack):
    with pytest.raises(ValueError, match='StepGrid'):
        StepGrid(period, slack)


def test_a_rate_that_does_not_divide_the_state_rate_keeps_its_average():
    stamps = [0.001 * i for i in range(0, 1001)]
    got = stepped(StepGrid(1 / 300), stamps)
    gaps = {round(b - a, 6) for a, b in zip(got, got[1:])}
    assert gaps == {0.003, 0.004} and len(got) == 301
