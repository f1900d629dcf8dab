"""A wrong parameter stops a node at start-up with a message that names it."""

import pathlib

from achord_common.param_spec import ParameterError, ParamSpec
from achord_common.params import declare_all
import pytest
import rclpy
from rclpy.node import Node

SPECS = [
    ParamSpec('robot_id', 'spot1', 'Robot id of this robot'),
    ParamSpec('port', 9000, 'UDP port', minimum=1, maximum=65535),
    ParamSpec('rate_bytes_per_s', 1e6, 'Link budget', minimum=1.0),
    ParamSpec('codec', 'bzip2', 'Payload codec', choices=('none', 'bzip2', 'zlib', 'lzma')),
]


def _declare(tmp_path: pathlib.Path, yaml_text: str):
    path = tmp_path / 'params.yaml'
    path.write_text(yaml_text)
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=context)
    try:
        node = Node('validated', context=context)
        return declare_all(node, SPECS)
    finally:
        context.try_shutdown()


def test_good_parameter_file_gives_typed_values(tmp_path):
    values = _declare(tmp_path, 'validated:\n  ros__parameters:\n    port: 7400\n'
                                '    codec: zlib\n')
    assert values == {'robot_id': 'spot1', 'port': 7400, 'rate_bytes_per_s': 1e6,
                      'codec': 'zlib'}


@pytest.mark.parametrize('line, message', [
    ('port: 70000', "parameter 'port' = 70000 is out of range 1..65535"),
    ('port: "9000"', "parameter 'port' = '9000' has type str, expected int"),
    ('rate_bytes_per_s: 5', "parameter 'rate_bytes_per_s' = 5 has type int, expected float"),
    ('rate_bytes_per_s: 0.0', "parameter 'rate_bytes_per_s' = 0.0 is out of range 1..inf"),
    ('codec: rar', "parameter 'codec' = 'rar' is not one of: none, bzip2, zlib, lzma"),
    # rclpy refuses it by the descriptor's range (+-1e308); the message says why.
    ('rate_bytes_per_s: .inf', "parameter 'rate_bytes_per_s' = inf is not a finite number"),
])
def test_bad_parameter_file_is_rejected_naming_the_parameter(tmp_path, line, message):
    with pytest.raises(ParameterError) as raised:
        _declare(tmp_path, f'validated:\n  ros__parameters:\n    {line}\n')
    assert message in str(raised.value)


def test_descriptor_is_read_only_with_range():
    from achord_common.params import descriptor
    desc = descriptor(SPECS[1])
    assert desc.read_only
    assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (1, 65535)


def test_check_refuses_what_the_descriptor_refuses():
    with pytest.raises(ParameterError, match="'rate_bytes_per_s' = inf is not a finite number"):
        SPECS[2].check(float('inf'))
