"""The bench for users with a ROS 2 Jazzy install: the nodes amb-bench up starts, same parameters.

    ros2 launch sim_node bench.launch.py                      # DDCB, lockstep, paper defaults
    ros2 launch sim_node bench.launch.py catcher:=sdcb daq:=false
    ros2 service call /amb/fail std_srvs/srv/Trigger
    ros2 launch sim_node bench.launch.py foxglove:=true foxglove_port:=8765     # + live view

Arguments: params_file (default: the installed config/bench.yaml), catcher (ddcb | sdcb),
daq (true | false), foxglove (false | true: daq_node's foxglove_bridge, the Foxglove live view),
foxglove_port (8765), foxglove_address (127.0.0.1; another address, given here on purpose,
serves the live view to other machines). Ctrl-C stops every node (launch sends SIGINT to each).

Network as with amb-bench (sim_node.bringup.network_env, docs/bench.md "Network"): closed to other
machines by default - ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the installed
config/fastdds_localhost.xml (loopback and shared memory only) as Fast DDS profile; launched with
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (or a peer in ROS_STATIC_PEERS) the bench is open.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, RegisterEventHandler, SetEnvironmentVariable,
                            UnsetEnvironmentVariable)
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from sim_node.network import network_env


def network_actions(profile):
    """Set/unset the variables amb-bench would change in this environment (before any node starts)."""
    want = network_env(os.environ, profile=profile)
    return ([SetEnvironmentVariable(k, v) for k, v in sorted(want.items()) if os.environ.get(k) != v] +
            [UnsetEnvironmentVariable(k) for k in sorted(set(os.environ) - set(want))])


def generate_launch_description():
    share = get_package_share_directory("sim_node")
    default_params = os.path.join(share, "config", "bench.yaml")
    params_file = LaunchConfiguration("params_file")
    catcher = LaunchConfiguration("catcher")
    # as amb-bench up: with daq_node, sample 0 waits for one reader of truth/loop, so the recorder's
    # pre-trigger ring starts at the plant's start
    recorders = PythonExpression(["1 if '", LaunchConfiguration("daq"), "'.strip().lower() in ('true', '1') else 0"])
    sim = Node(package="sim_node", executable="sim_node", name="sim_node", namespace="amb", output="screen",
               parameters=[params_file, {"catcher": catcher, "startup_recorders": recorders}])
    controller = Node(package="controller_node", executable="controller_node", name="controller_node",
                      namespace="amb", output="screen", parameters=[params_file])
    daq = Node(package="daq_node", executable="daq_node", name="daq_node", namespace="amb", output="screen",
               parameters=[params_file, {"catcher": catcher}], condition=IfCondition(LaunchConfiguration("daq")))
    # the live view (amb-bench up --foxglove): the address argument is the on-purpose switch, as
    # amb-bench's --foxglove-address; its default is loopback
    foxglove = Node(package="daq_node", executable="foxglove_bridge", name="foxglove_bridge", namespace="amb",
                    output="screen", parameters=[params_file, {
                        "port": LaunchConfiguration("foxglove_port"),
                        "address": LaunchConfiguration("foxglove_address"), "open_to_network": True}],
                    condition=IfCondition(LaunchConfiguration("foxglove")))
    # like amb-bench up: when one node ends, stop the others
    stop_all = [RegisterEventHandler(OnProcessExit(target_action=action, on_exit=[
        EmitEvent(event=Shutdown(reason=f"{name} exited"))])) for name, action in
        (("sim_node", sim), ("controller_node", controller))]
    return LaunchDescription([
        *network_actions(os.path.join(share, "config", "fastdds_localhost.xml")),
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS parameters file of the three nodes"),
        DeclareLaunchArgument("catcher", default_value="ddcb", description="catcher bearing: ddcb | sdcb"),
        DeclareLaunchArgument("daq", default_value="true", description="start daq_node (recording)"),
        DeclareLaunchArgument("foxglove", default_value="false",
                              description="start the Foxglove live view (daq_node foxglove_bridge)"),
        DeclareLaunchArgument("foxglove_port", default_value="8765", description="port of the live view"),
        DeclareLaunchArgument("foxglove_address", default_value="127.0.0.1",
                              description="address of the live view (not loopback: open to other machines)"),
        sim, controller, daq, foxglove, *stop_all,
    ])
