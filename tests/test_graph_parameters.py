"""Which clock each node of a graph gets (kapvik_bringup.graph.node_parameters, pure), and
what a lockstep commander waits for before it runs the plant (its TickLog, pure)."""

from __future__ import annotations

from kapvik_bringup.graph import STAMP_CLOCK_ROLES, GraphOptions, node_parameters

ROLES = ('description', 'plant', 'encoder', 'controller', 'planner', 'recorder')


def clocks(options: GraphOptions) -> dict[str, tuple[bool, bool]]:
    """role -> (use_sim_time, clock_from_stamps)."""
    return {role: (node_parameters(role, options)['use_sim_time'],
                   bool(node_parameters(role, options).get('clock_from_stamps', False)))
            for role in ROLES}


def test_in_one_process_the_lockstep_nodes_that_read_a_clock_run_on_sim_time():
    got = clocks(GraphOptions(mode='lockstep', processes=False))
    # the plant owns /clock, the description publishes once, the encoder stamps each
    # reading with its true state's stamp: none of them reads the simulated clock
    assert got == {'description': (False, False), 'plant': (False, False),
                   'encoder': (False, False), 'controller': (True, False),
                   'planner': (True, False), 'recorder': (True, False)}


def test_in_processes_of_their_own_the_clock_follows_the_loop_not_a_clock_subscription():
    got = clocks(GraphOptions(mode='lockstep', processes=True))
    for role in STAMP_CLOCK_ROLES:
        assert got[role] == (False, True), role
    assert got['encoder'] == (False, False)
    # only the roles in processes of their own
    mixed = clocks(GraphOptions(mode='lockstep', processes=('controller',)))
    assert mixed['controller'] == (False, True)
    assert mixed['planner'] == (True, False)


def test_a_lean_bag_without_clock_leaves_the_recorder_on_sim_time():
    got = clocks(GraphOptions(mode='lockstep', processes=True, lean_bag=True))
    assert got['recorder'] == (True, False)


def test_realtime_nodes_read_no_simulated_clock():
    assert set(clocks(GraphOptions(mode='realtime', processes=True)).values()) \
        == {(False, False)}


def test_the_commander_knows_which_planner_trajectory_the_controller_follows():
    """TickLog.follows, what a lockstep commander waits for before it runs the plant."""
    from types import SimpleNamespace

    from kapvik_bringup.tick_log import TickLog

    def owner(source: str, moving: bool, sec: int, nanosec: int) -> SimpleNamespace:
        return SimpleNamespace(source=source, moving=moving,
                               trajectory_end=SimpleNamespace(sec=sec, nanosec=nanosec))

    log = TickLog(('j1', 'j2', 'j3', 'j4'), 100.0)
    end = 5 * 10**9 + 250_000_000
    assert not log.follows(end)
    log.on_reference_owner(owner('follow_joint_trajectory', True, 5, 250_000_000))
    log.on_reference_owner(owner('planner', False, 5, 250_000_000))   # held, not moving
    assert not log.follows(end)
    log.on_reference_owner(owner('planner', True, 5, 250_000_400))    # float seconds' end
    assert log.follows(end) and not log.follows(end + 1_000_000)
