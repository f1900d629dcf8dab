"""The entry point turns a malformed command line into one error line and exit code 2."""

from achord_common.entrypoint import run_node
import pytest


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
