"""A bring-up finds nodes by short name or module:Class and refuses anything else clearly."""

from achord_bringup.node_registry import KNOWN_NODES, parse_list, resolve, UnknownNodeError
import pytest


def test_every_known_node_resolves_to_a_class():
    for name in KNOWN_NODES:
        cls = resolve(name)
        assert isinstance(cls, type) and cls.__name__ == KNOWN_NODES[name].split(':')[1]


def test_module_class_paths_resolve_too():
    assert resolve('achord_data_reporter.node:DataReporterNode') is resolve('data_reporter')


@pytest.mark.parametrize('name, message', [
    ('mm_bridgee', "unknown node 'mm_bridgee'"),
    ('no_such_module:Thing', 'cannot import no_such_module'),
    ('achord_data_reporter.node:NoSuchNode', 'has no NoSuchNode'),
    ('os:path', 'os.path is not an rclpy Node class'),
    ('achord_data_reporter.node:main', 'node.main is not an rclpy Node class'),
    ('achord_common.param_spec:ParamSpec', 'ParamSpec is not an rclpy Node class'),
    ('.node:Thing', 'cannot import .node'),
])
def test_unknown_nodes_are_named(name, message):
    with pytest.raises(UnknownNodeError, match=message):
        resolve(name)


def test_node_lists_split_and_refuse_empty_or_repeated_entries():
    assert parse_list(' mm_bridge, data_reporter ') == ['mm_bridge', 'data_reporter']
    with pytest.raises(UnknownNodeError, match='empty entry'):
        parse_list('mm_bridge,,data_reporter')
    with pytest.raises(UnknownNodeError, match='twice'):
        parse_list('mm_bridge,mm_bridge')
