"""The entry point turns a malformed command line into one error line and exit code 2."""

from achord_common.entrypoint import run_node, run_nodes
import pytest
import rclpy
from rclpy.node import Node


@pytest.mark.parametrize('args, needle', [
    (['--ros-args', '-p', 'topics.a.destinations:=[base,7]'], 'topics.a.destinations:=[base,7]'),
    (['--ros-args', '--params-file', '/nonexistent/params.yaml'], '/nonexistent/params.yaml'),
])
def test_a_command_line_rcl_cannot_parse_is_exit_code_2_naming_it(capsys, args, needle):
    made = []
    assert run_node(lambda: made.append('node'), args) == 2
    assert not made, 'no node is made from a command line rcl refused'
    err = capsys.readouterr().err
    assert err.startswith('error: ') and needle in err and 'Traceback' not in err, err


class _RefusingNode(Node):
    """A real node whose core refuses a value after the node exists (not a ParameterError)."""

    def __init__(self) -> None:
        super().__init__('refusing')
        raise ValueError('radius = -1 must be >= 0')


class _StoppedWhileStarting(Node):
    """A node whose start-up is cut by SIGINT: the context shuts down before it is made."""

    def __init__(self) -> None:
        rclpy.shutdown()  # what the SIGINT handler does
        super().__init__('stopped_while_starting')


def test_a_robot_stopped_during_its_start_up_exits_0_without_an_error(capsys):
    # rcl refuses a node in a shut-down context (RCLError); before, that read as a node that
    # did not start, exit 1 (seen in test_config_files: SIGINT while a robot's third node
    # was being made).
    assert run_nodes([_StoppedWhileStarting], ['--ros-args']) == 0
    err = capsys.readouterr().err
    assert 'did not start' not in err and 'Traceback' not in err, err


@pytest.mark.parametrize('debug', ['', '1'])
def test_a_node_failing_to_start_is_one_error_line_the_traceback_only_when_asked(
        capsys, monkeypatch, debug):
    monkeypatch.setenv('ACHORD_DEBUG', debug)
    assert run_node(_RefusingNode, ['--ros-args']) == 1
    assert not rclpy.ok(), 'the context is shut down after a failed start'
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert last.startswith('error: _RefusingNode did not start: ValueError: radius = -1'), err
    assert ('Traceback' in err) == bool(debug), err
    if not debug:
        assert err.count('\n') == 1 and 'ACHORD_DEBUG=1' in err, err
