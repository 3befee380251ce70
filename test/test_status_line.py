"""The one-line status of ``hmppi status`` / ``run.sh``, from merged /diagnostics values."""

from hmppi_ros.tools.common import status_line

BASE = {
    'hmppi_sim: sim': {'sim_time_s': 12.34, 'real_time_factor': 0.998, 'step_rate_hz': 999.0},
    'hmppi_planner: planner': {'position_error_m': 0.0042, 'orientation_error_rad': 0.021,
                               'rate_hz': 10.0, 'compute_ms_p50': 6.2, 'goal_reached': False},
    'hmppi_controller: controller': {'rate_hz': 198.0, 'compute_ms_p50': 1.1},
}


def test_status_line_without_a_world_has_no_collision_part():
    line = status_line(BASE)
    assert line == ('t 12.3 s | EE err 0.0042 m 0.021 rad | sim RTF 1.00 999 Hz | '
                    'ctrl 198 Hz 1.1 ms | plan 10.0 Hz 6 ms | goal pending')


def test_status_line_shows_collisions_and_clearance_with_a_world():
    diag = {k: dict(v) for k, v in BASE.items()}
    diag['hmppi_sim: sim'].update(obstacles=1, collisions=3, min_clearance_m=0.0312)
    assert status_line(diag).endswith('goal pending | collisions 3, clearance 3.1 cm')
    diag['hmppi_sim: sim']['min_clearance_m'] = float('inf')     # nothing within 0.3 m
    assert status_line(diag).endswith('collisions 3, clearance -')


def test_ros_trials_take_collisions_from_the_sim_diagnostics():
    from hmppi_ros.experiments.ros_runner import sim_collisions
    diag = {**BASE, 'hmppi_sim: sim': {'collisions': 4, 'min_clearance_m': -0.002}}
    assert sim_collisions(diag, world=True) == {'collisions': 4, 'min_clearance_m': -0.002}
    assert sim_collisions(diag, world=False) == {'collisions': 0, 'min_clearance_m': None}
    far = {'hmppi_sim: sim': {'collisions': 0, 'min_clearance_m': float('inf')}}
    assert sim_collisions(far, world=True) == {'collisions': 0, 'min_clearance_m': None}
    assert sim_collisions(BASE, world=True) == {'collisions': None, 'min_clearance_m': None}
