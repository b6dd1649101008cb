"""The UVMS graph in one command: ``ros2 launch uvms_bringup uvms.launch.py``.

Starts the four nodes with their installed parameter files (``share/<package>/config/``),
in real time by default, and brings the managed (lifecycle) nodes up in order: every one
of :data:`MANAGED` is started with ``autostart: false`` as a ``launch_ros`` ``LifecycleNode``
and configured, in the order of :data:`NODES` (simulator, planner, allocator, recorder),
each ``configure`` asked for when the one before reached ``inactive``; once the last is
configured they are activated in the same order, each when the one before is ``active``.
A refused configure stops the chain (the launch log says ``Failed to make transition``;
the node's log and ``/diagnostics`` name the field): nothing is activated on a half
configured graph. Nodes not (yet) managed start as plain nodes and run at once.

Why events rather than each node's ``autostart``: ``autostart`` configures every node on
its own as its process comes up, in no defined order; the events give the order
(nav2's lifecycle manager does the same through the same services), and leave every
node to ``ros2 lifecycle set`` afterwards.

Arguments: ``timing_mode`` (``realtime`` | ``lockstep``), ``output_dir`` (the recorder's
bag folder; empty: ``runs/record_<UTC time>``), ``method`` (the planner's). Example::

    ros2 launch uvms_bringup uvms.launch.py output_dir:=runs/launched method:=cmp

This file imports only names of the ``launch`` / ``launch_ros`` jazzy releases
(``test/bringup/test_launch_file.py`` checks it against the list it holds).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events import matches_node_name
from launch_ros.events.lifecycle import ChangeState
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

# (package, executable = node name, parameter file in share/<package>/config/), in the
# bring-up order of uvms_bringup.lifecycle.BRING_UP_ORDER
NODES = (
    ('uvms_sim', 'sim_node', 'sim.yaml'),
    ('uvms_planner', 'planner_node', 'planner.yaml'),
    ('uvms_allocator', 'allocator_node', 'allocator.yaml'),
    ('uvms_bringup', 'recorder_node', 'recorder.yaml'),
)
# The managed nodes: uvms_bringup.lifecycle.LIFECYCLE_NODES (a test keeps them equal).
MANAGED = ('sim_node', 'planner_node', 'allocator_node', 'recorder_node')
# name: (default, choices or None, description)
ARGUMENTS = {
    'timing_mode': ('realtime', ['realtime', 'lockstep'], "the simulator's timing mode"),
    'output_dir': ('', None, "the recorder's bag folder (must not exist); empty: "
                             'runs/record_<UTC time> in the working directory'),
    'method': ('udmp_partial', ['udmp_partial', 'udmp_total', 'cmp'], "the planner's method"),
}
# node -> {parameter: launch argument}
OVERRIDES = {
    'sim_node': {'timing_mode': 'timing_mode'},
    'planner_node': {'method': 'method'},
    'recorder_node': {'output_dir': 'output_dir'},
}
# lifecycle_msgs/msg/Transition ids (kept here: this file imports launch and launch_ros only)
TRANSITION_CONFIGURE = 1
TRANSITION_ACTIVATE = 3


def _node(package, name, params_file):
    """Return the action that starts one node (a LifecycleNode where it is managed)."""
    overrides = {param: ParameterValue(LaunchConfiguration(arg), value_type=str)
                 for param, arg in OVERRIDES.get(name, {}).items()}
    parameters = [PathJoinSubstitution([FindPackageShare(package), 'config', params_file]),
                  overrides]
    if name not in MANAGED:
        return Node(package=package, executable=name, name=name, output='screen',
                    parameters=parameters)
    return LifecycleNode(package=package, executable=name, name=name, namespace='',
                         output='screen', parameters=[*parameters, {'autostart': False}])


def _change(name, transition_id):
    """Return the event that asks ``name`` for one transition."""
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_node_name(name),
                                       transition_id=transition_id))


def _after(action, start_state, goal_state, then):
    """Return a one-shot handler: when ``action`` goes start -> goal, emit ``then``."""
    return RegisterEventHandler(OnStateTransition(
        target_lifecycle_node=action, start_state=start_state, goal_state=goal_state,
        entities=[then], handle_once=True))


def _bring_up(actions):
    """Return the ordered lifecycle: configure each in turn, then activate each in turn."""
    managed = [name for _pkg, name, _file in NODES if name in MANAGED]
    if not managed:
        return []
    steps = []
    for here, after in zip(managed, [*managed[1:], None], strict=True):
        then = (_change(after, TRANSITION_CONFIGURE) if after is not None
                else _change(managed[0], TRANSITION_ACTIVATE))
        steps.append(_after(actions[here], 'configuring', 'inactive', then))
    for here, after in zip(managed[:-1], managed[1:], strict=True):
        steps.append(_after(actions[here], 'activating', 'active',
                            _change(after, TRANSITION_ACTIVATE)))
    return [*steps, _change(managed[0], TRANSITION_CONFIGURE)]


def generate_launch_description():
    """Return the launch description of the four-node graph."""
    arguments = [DeclareLaunchArgument(name, default_value=default, choices=choices,
                                       description=text)
                 for name, (default, choices, text) in ARGUMENTS.items()]
    actions = {name: _node(package, name, params_file)
               for package, name, params_file in NODES}
    return LaunchDescription([*arguments, *actions.values(), *_bring_up(actions)])
