"""The contract table and what is derived from it: constants, names under a namespace, the
recorder's topic list, QoS look-ups."""
from __future__ import annotations

import pytest
from rclpy.qos import ReliabilityPolicy

from auv_dive_ros import contract


def test_constants_come_from_the_table() -> None:
    names = {t.name for t in contract.TOPICS}
    for const in ('CLOCK', 'ODOM', 'ODOM_NED', 'DIVING_STATE', 'FINS', 'SIM_TRUTH',
                  'CMD_PITCH_TORQUE', 'CMD_FINS', 'CMD_SPEED', 'REFERENCE_DEPTH',
                  'CONTROLLER_INTERNALS', 'DIAGNOSTICS'):
        assert getattr(contract, const) in names, const
    assert len(names) == len(contract.TOPICS)        # each topic declared once
    assert contract.ALL_TOPICS == {t.name: t.type for t in contract.TOPICS}
    assert [n.name for n in contract.NODES] == [
        contract.SIMULATOR_NODE, contract.CONTROLLER_NODE, contract.CONTROLLER_NODE,
        contract.RECORDER_NODE, contract.PLAYER_NODE]
    assert [n.executable for n in contract.NODES] == [
        'simulator', 'controller', 'controller_lifecycle', 'recorder', 'player']
    assert contract.node_spec(contract.CONTROLLER_NODE).executable == 'controller'   # plain


def test_only_clock_and_diagnostics_are_absolute() -> None:
    assert contract.CLOCK == '/clock' and contract.DIAGNOSTICS == '/diagnostics'
    assert {t.name for t in contract.TOPICS if t.absolute} == {'/clock', '/diagnostics'}
    assert contract.ODOM == 'odom' and contract.CMD_PITCH_TORQUE == 'cmd/pitch_torque'


def test_every_topic_row_is_complete() -> None:
    node_names = {n.name for n in contract.NODES}
    for t in contract.TOPICS:
        assert t.qos in contract.QOS and t.frame and '/msg/' in t.type, t
        for who in t.publishers + t.subscribers:
            assert who in node_names or (who.startswith('(') and who.endswith(')')), who
        assert t.publishers, t
    for q in contract.QOS.values():
        assert q.why and q.depth > 0


@pytest.mark.parametrize('name, ns, full', [
    ('odom', '', '/odom'), ('odom', '/auv1', '/auv1/odom'), ('odom', 'auv1/', '/auv1/odom'),
    ('sim/truth', '/a/b', '/a/b/sim/truth'), ('/clock', '/auv1', '/clock'),
    ('/diagnostics', '', '/diagnostics'), ('odom', '/', '/odom'),
])
def test_resolve_like_rcl(name: str, ns: str, full: str) -> None:
    assert contract.resolve(name, ns) == full


def test_topic_spec_accepts_every_form() -> None:
    assert contract.topic_spec('odom').name == 'odom'
    assert contract.topic_spec('/odom').name == 'odom'
    assert contract.topic_spec('/auv1/odom').name == 'odom'
    assert contract.topic_spec('/auv1/odom_ned').name == 'odom_ned'
    assert contract.topic_spec('/auv1/sim/truth').name == 'sim/truth'
    assert contract.topic_spec('clock').name == '/clock'
    assert contract.topic_spec('/clock').name == '/clock'
    assert contract.topic_spec('/auv1/clock') is None          # an absolute topic never moves
    assert contract.topic_spec('/tf') is None
    assert contract.type_of('/auv2/cmd/pitch_torque') == 'geometry_msgs/msg/WrenchStamped'
    assert contract.type_of('diagnostics') == 'diagnostic_msgs/msg/DiagnosticArray'


def test_recorded_topics_for_several_vehicles() -> None:
    one = contract.recorded_topics()
    assert set(one) == {contract.resolve(t.name) for t in contract.TOPICS if t.recorded}
    two = contract.recorded_topics(['/auv1', '/auv2'])
    relative = [t for t in contract.TOPICS if t.recorded and not t.absolute]
    assert len(two) == 2 * len(relative) + 2
    assert two['/auv1/odom'] == two['/auv2/odom'] == 'nav_msgs/msg/Odometry'
    assert two['/clock'] == 'rosgraph_msgs/msg/Clock' and '/auv1/clock' not in two


def test_qos_for_topic_in_any_form() -> None:
    assert contract.qos_for_topic('/auv1/cmd/pitch_torque').depth == contract.QOS_STREAM_DEPTH
    assert contract.qos_for_topic('/diagnostics').depth == 10
    assert contract.qos_for_topic('diagnostics').depth == 10
    assert contract.qos_for_topic('/auv1/reference/depth').depth == 10
    assert contract.qos_for_topic('unknown') == contract.QOS_STATE
    assert contract.QOS_STATE_BEST_EFFORT.reliability == ReliabilityPolicy.BEST_EFFORT
    assert contract.QOS['state'].text == 'reliable, keep last 1000'


def test_who_publishes_and_subscribes() -> None:
    sim_pubs = {t.name for t in contract.published_by(contract.SIMULATOR_NODE)}
    assert sim_pubs == {'/clock', 'odom', 'odom_ned', 'diving_state', 'fins', 'sim/truth',
                        '/diagnostics'}
    ctl_subs = {t.name for t in contract.subscribed_by(contract.CONTROLLER_NODE)}
    assert ctl_subs == {'/clock', 'odom', 'sim/truth', 'reference/depth'}
    assert len(contract.subscribed_by(contract.RECORDER_NODE)) == len(contract.TOPICS)
    with pytest.raises(KeyError, match='no node'):
        contract.node_spec('nope')
