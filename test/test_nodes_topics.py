"""The topic contract (raed_ros/contract/topics.py) agrees with INTERFACES.md and the nodes."""

import ast
import pathlib
import re

from raed_ros.contract import topics
from raed_ros.nodes import qos
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

ROOT = pathlib.Path(__file__).resolve().parent.parent
NODES = ROOT / 'raed_ros' / 'nodes'
# The role of each node module that creates publishers / subscriptions.
ROLES = {'aurora_node.py': topics.AURORA, 'episode_client.py': topics.AURORA,
         'simulator_node.py': topics.SIMULATOR, 'distraction_node.py': topics.DISTRACTION,
         'episode_bridge_node.py': topics.BRIDGE}
# Node modules that also create endpoints, outside the episode contract: the
# stand-in cell speaks a camera's and an arm's topics, the recorder and the replay
# take their topics from a parameter / a bag.
OUTSIDE_CONTRACT = {'live_cell_node.py', 'recorder_node.py', 'replay.py',
                    'operator_terminal.py'}


def readme_table(heading):
    """Return the rows (lists of cells) of the first table after ``heading`` in INTERFACES.md."""
    lines = (ROOT / 'docs' / 'INTERFACES.md').read_text().splitlines()
    start = next(n for n, line in enumerate(lines) if line.strip() == heading)
    rows = []
    for line in lines[start + 1:]:
        if line.startswith('|'):
            rows.append([cell.strip() for cell in line.strip().strip('|').split('|')])
        elif rows:
            break
    return rows[2:]   # no header, no separator


def plain(cell):
    """Return a table cell without Markdown back-ticks."""
    return cell.replace('`', '').strip()


def test_readme_topic_table_is_the_contract():
    rows = readme_table('## Topics')
    assert [plain(row[0]) for row in rows] == [t.name for t in topics.CONTRACT]
    for name, kind, ends, profile, message in rows:
        topic = topics.topic(plain(name))
        assert plain(kind) == topic.message_type, name
        source, _, sinks = ends.partition('->')
        assert [s.strip() for s in source.split(',')] == list(topic.publishers), name
        assert [s.strip() for s in sinks.split(',')] == list(topic.subscribers), name
        main, *others = re.findall(r'\b(EPISODE|SENSOR|LATCHED|RESULTS)\b', profile)
        assert main == topic.qos and tuple(others) == topic.subscriber_qos, name
        assert message == topic.message, name


def test_readme_qos_table_is_the_profiles():
    reliability = {'reliable': ReliabilityPolicy.RELIABLE,
                   'best effort': ReliabilityPolicy.BEST_EFFORT}
    durability = {'volatile': DurabilityPolicy.VOLATILE,
                  'transient local': DurabilityPolicy.TRANSIENT_LOCAL}
    rows = readme_table('### QoS profiles (`raed_ros/nodes/qos.py`)')
    assert sorted(row[0] for row in rows) == sorted(qos.PROFILES)
    for name, reliable, history, durable, _ in rows:
        profile = qos.profile(name)
        assert profile.reliability == reliability[reliable], name
        assert profile.durability == durability[durable], name
        if history == 'KEEP_ALL':
            assert profile.history == HistoryPolicy.KEEP_ALL, name
        else:
            kind, depth = history.split()
            assert kind == 'KEEP_LAST' and profile.history == HistoryPolicy.KEEP_LAST, name
            assert profile.depth == int(depth), name
    for topic in topics.CONTRACT:
        for name in (topic.qos,) + topic.subscriber_qos:
            qos.profile(name)


def endpoints():
    """Yield (role, 'publisher' | 'subscription', message class, topic, qos name or None)."""
    for module, role in ROLES.items():
        for node in ast.walk(ast.parse((NODES / module).read_text())):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ('create_publisher', 'create_subscription')):
                continue
            kind = node.func.attr.removeprefix('create_')
            message, name = node.args[0], node.args[1]
            if not (isinstance(name, ast.Attribute) and name.value.id == 'topics'):
                # The bridge's camera / arm side is a driver's topics, not the contract.
                assert role == topics.BRIDGE, \
                    f'{module}:{node.lineno}: topic names come from raed_ros.contract.topics'
                continue
            profile = node.args[2 if kind == 'publisher' else 3]
            if (isinstance(profile, ast.Call) and isinstance(profile.func, ast.Attribute)
                    and profile.func.attr in ('inbound', 'observation_qos')):
                # aurora_node's bounded result queues (qos.inbound): RESULTS.
                profile = 'RESULTS'
            else:
                profile = profile.attr if (isinstance(profile, ast.Attribute)
                                           and profile.value.id == 'qos') else None
            yield role, kind, message.id, getattr(topics, name.attr), profile


def test_the_nodes_use_the_contracts_types_qos_and_ends():
    seen = set()
    for role, kind, message, name, profile in endpoints():
        topic = topics.topic(name)
        assert topic.message_type.endswith('/' + message), (role, name, message)
        ends = topic.publishers if kind == 'publisher' else topic.subscribers
        assert role in ends, (role, kind, name)
        if profile is not None:
            allowed = (topic.qos,) + (topic.subscriber_qos if kind == 'subscription' else ())
            assert profile in allowed, (role, name, profile)
        seen.add((role, kind, name))
    # Every end the contract names for a node is created by that node.
    for topic in topics.CONTRACT:
        for role in topic.publishers:
            assert (role, 'publisher', topic.name) in seen, topic.name
        for role in topic.subscribers:
            if role != topics.VIEWERS:
                assert (role, 'subscription', topic.name) in seen, topic.name


def test_every_node_module_is_either_in_the_contract_or_named_outside_it():
    creating = {path.name for path in NODES.glob('*.py')
                if 'create_publisher(' in path.read_text()
                or 'create_subscription(' in path.read_text()}
    assert creating == set(ROLES) | OUTSIDE_CONTRACT


def test_the_stamp_rule_is_what_convert_does():
    from raed_ros.nodes import convert
    assert '10**9' in topics.STAMP_RULE
    for episode in (0, 1, 10 ** 9 - 1, 10 ** 9, 123 * 10 ** 9 + 456, 10 ** 15 + 7):
        stamp = convert.episode_stamp(episode)
        assert (stamp.sec, stamp.nanosec) == (episode // 10 ** 9, episode % 10 ** 9)
        assert convert.stamp_episode(stamp) == episode
