"""hmppi record without a stack: ros2msg definitions and an MCAP file read back by
mcap-ros2-support's decoder (an independent CDR and schema parser)."""

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from hmppi_ros.ros import msgs, viz
from hmppi_ros.tools import record

FAKE = {
    ('demo', 'Outer'): '# a comment line\nHeader header\nInner[] items\nint32 N=3\n'
                       'demo/Inner single\nfloat64 x 0.5\n',
    ('demo', 'Inner'): 'string<=8 label\ngeometry_msgs/Point[<=4] pts\nuint8[3] raw\n',
    ('std_msgs', 'Header'): 'builtin_interfaces/Time stamp\nstring frame_id\n',
    ('builtin_interfaces', 'Time'): 'int32 sec\nuint32 nanosec\n',
    ('geometry_msgs', 'Point'): 'float64 x\nfloat64 y\nfloat64 z\n',
}


def fake_reader(pkg, name):
    return FAKE[(pkg, name)]


def test_field_types_skip_primitives_constants_and_suffixes():
    assert record.field_types(FAKE[('demo', 'Outer')], 'demo') == [
        'std_msgs/Header', 'demo/Inner']
    assert record.field_types(FAKE[('demo', 'Inner')], 'demo') == ['geometry_msgs/Point']


def test_message_definition_layout_depth_first_each_once():
    text = record.message_definition('demo/msg/Outer', reader=fake_reader)
    blocks = text.split('=' * 80 + '\n')
    assert blocks[0] == FAKE[('demo', 'Outer')]
    heads = [b.splitlines()[0] for b in blocks[1:]]
    assert heads == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time', 'MSG: demo/Inner',
                     'MSG: geometry_msgs/Point']
    assert blocks[3] == 'MSG: demo/Inner\n' + FAKE[('demo', 'Inner')]
    with pytest.raises(ValueError, match='not a message type'):
        record.message_definition('JointState', reader=fake_reader)


def test_mcap_file_decodes_with_mcap_ros2(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = tmp_path / 'x.mcap'
    sink = record.McapSink(path)
    sink.channel('/joint_states', 'sensor_msgs/msg/JointState')
    sink.channel('/robot_description', 'std_msgs/msg/String')
    sink.channel('/hmppi_planner/rollouts', 'visualization_msgs/msg/MarkerArray')
    for i in range(5):
        js = msgs.joint_state(msgs.to_stamp(0.001 * i), [0.1 * i, 0.2], [0.0, -1.0], [3.0, 4.0],
                              ['j1', 'j2'], msg=JointState())
        sink.write('/joint_states', serialize_message(js), t_ns=1_000_000 * i)
    sink.write('/robot_description', serialize_message(String(data='<robot name="r"/>')))
    ma = viz.rollout_markers(msgs.to_stamp(1.0), np.ones((2, 3, 3)), [1.0, 2.0])
    sink.write('/hmppi_planner/rollouts', serialize_message(ma))
    sink.close()
    sink.write('/joint_states', b'after close is ignored')
    assert record.read_counts(path) == {'/joint_states': 5, '/robot_description': 1,
                                        '/hmppi_planner/rollouts': 1}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        decoded = list(reader.iter_decoded_messages())
    by_topic = {}
    for schema, channel, message, obj in decoded:
        assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
        by_topic.setdefault(channel.topic, []).append(obj)
    last = by_topic['/joint_states'][-1]
    assert list(last.name) == ['j1', 'j2']
    assert list(last.position) == pytest.approx([0.4, 0.2])
    assert list(last.effort) == [3.0, 4.0]
    assert last.header.stamp.nanosec == 4_000_000
    assert by_topic['/robot_description'][0].data == '<robot name="r"/>'
    markers = by_topic['/hmppi_planner/rollouts'][0].markers
    assert len(markers) == 3 and len(markers[2].points) == 3


def test_reader_counts_an_empty_recording(tmp_path):
    path = tmp_path / 'empty.mcap'
    record.McapSink(path).close()
    assert record.read_counts(path) == {}


def test_main_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / 'a.mcap'
    out.write_bytes(b'x')
    assert record.main(['--out', str(out), '--duration', '1']) == 1
    assert 'exists' in capsys.readouterr().err
    assert out.read_bytes() == b'x'
    assert record.main(['--out', str(tmp_path / 'b.mcap'), '--duration', '0']) == 1
    assert not (tmp_path / 'b.mcap').exists()


def test_definitions_come_from_the_installed_msg_files():
    # MarkerArray's full definition resolves from the installed .msg files.
    text = record.message_definition('visualization_msgs/msg/MarkerArray')
    assert 'MSG: visualization_msgs/Marker' in text and MarkerArray is not None
