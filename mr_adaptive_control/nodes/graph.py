"""
The ``graph`` executable: chosen nodes composed in one process on one executor.

Design note. The ROS 2 composition idea without components: ``graph`` builds the nodes
named by the ``nodes`` parameter (default: the fully adaptive loop with the plant) in this
process, all under the global ``--ros-args`` (so ``-p``, ``--params-file``, ``__ns`` apply to
each), and spins them on one EventsExecutor for the lowest latency. Each node keeps its own
name, parameters, lifecycle services and topics, exactly as when it runs alone with
``ros2 run`` (``-p lifecycle.autostart:=false`` leaves every one unconfigured); between them
the contract topics take the intra-process path of ``nodes/intra.py`` (as rclcpp's
intra-process communication does for composed components), and DDS only for readers in
other processes.

    graph --ros-args -p nodes:="[plant, lqg_controller]" -p lqg_controller.voltage_law:=...

Per-node parameters go in a params file under the node's name; the shared ones under ``/**``.
"""

import sys

import rclpy
from rclpy.node import Node

from mr_adaptive_control import params
from mr_adaptive_control.nodes import parameters
from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
from mr_adaptive_control.nodes.damper_identifier import DamperIdentifierNode
from mr_adaptive_control.nodes.inverse_controller import InverseControllerNode
from mr_adaptive_control.nodes.lqg_controller import LQGControllerNode
from mr_adaptive_control.nodes.plant import PlantNode
from mr_adaptive_control.nodes.reference_controller import ReferenceControllerNode
from mr_adaptive_control.nodes.runner import check_params_files, run_nodes

#: The nodes ``graph`` (and the harness) can build, by the name of their executable.
NODE_CLASSES = {'plant': PlantNode, 'damper_identifier': DamperIdentifierNode,
                'inverse_controller': InverseControllerNode,
                'reference_controller': ReferenceControllerNode,
                'lqg_controller': LQGControllerNode, 'constant_voltage': ConstantVoltageNode}


def _chosen_nodes(args):
    """Read the ``nodes`` parameter from the command line (a throw-away node in a context)."""
    context = rclpy.Context()
    rclpy.init(args=args, context=context,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        probe = Node('graph', context=context, start_parameter_services=False,
                     enable_rosout=False)
        names = parameters.declare(probe, params.NODES['graph'])['nodes']
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return names


def main(args=None):
    """Entry point of the ``graph`` executable."""
    args = sys.argv if args is None else args
    problem = check_params_files(list(args))
    if problem:
        print(f'graph: invalid configuration: {problem}', file=sys.stderr)
        raise SystemExit(2)
    try:
        names = _chosen_nodes(args)
    except Exception as exc:  # noqa: B902 - bad arguments: one line
        print(f'graph: invalid configuration: {exc}'.splitlines()[0], file=sys.stderr)
        raise SystemExit(2)
    raise SystemExit(run_nodes([lambda n=n: NODE_CLASSES[n]() for n in names], args=args,
                               prog='graph'))
