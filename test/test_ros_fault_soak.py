"""A 30 s soak (the short form of `hmppi soak --minutes 10`): three nodes, a push every 10 s
and a new goal every 15 s; no node dies, every push is accepted, memory is sampled and rates
are reported per minute.

Real processes in an isolated ROS_DOMAIN_ID (95-101, leased with a lock), localhost
discovery.
"""

import io

import pytest

from hmppi_ros.tools import soak

pytestmark = pytest.mark.ros


def test_short_soak(tmp_path):
    out = io.StringIO()
    s = soak.Soak(minutes=0.5, push_every=10.0, goal_every=15.0, sample_every=2.0,
                  log_dir=tmp_path, out=out, domain_range=(95, 101))
    result = s.run()
    soak.report(result, out)
    text = out.getvalue()
    print(text)
    assert not result['crashed'], text
    assert result['exit_codes'] == {'sim': 0, 'planner': 0, 'controller': 0}, text
    assert len(result['pushes']) == 3 and all(p['success'] for p in result['pushes']), text
    # Reaching under pushes is test_ros_push's job; on a loaded 2-core machine a 15 s window
    # with a push inside it is too short to require it here.
    assert len(result['goals']) == 2, text
    for node, m in result['memory'].items():
        assert m['rss_baseline_mib'] > 50 and m['rss_growth'] is not None, (node, m)
    for label, buckets in result['per_minute'].items():
        assert buckets[0]['n'] >= 10 and buckets[0]['median'] > 0, (label, buckets)
    assert 'per-minute rates' in text and ('PASSED' in text or 'FAILED' in text)
