"""
Launch-free harness: build a node graph in one process, run it, collect topics as numpy arrays.

Public API
----------
:class:`Graph` builds chosen nodes (names of :data:`NODES`) with shared and per-node parameter
overrides, gives them their own ``rclpy.Context`` (so many graphs can be built one after the
other in one process, in any order, with nothing leaked), spins them in one executor
(EventsExecutor, falling back to SingleThreadedExecutor), and collects chosen topics::

    from mr_adaptive_control.harness import Graph
    with Graph(['plant', 'constant_voltage'],
               params={'duration': 1.0, 'excitation.time_scale': 5.0},
               node_params={'constant_voltage': {'voltage': 2.25}}) as graph:
        graph.run()                      # lockstep until the plant's duration is done
        res = graph.result()             # RunResult aligned like core.runner.run's
        state = graph.topic('/structure/state')   # TopicData: k, t, position, velocity

:func:`run_graph` runs one strategy of the paper's comparison through the graph with the
offline runner's parameter values and gives the histories, counters and the offline runner's
metrics (``mrac simulate --graph``, ``mrac demo``); :func:`simulate_graph` returns only the
metrics.

``Graph(..., lockstep=False)`` runs in real time: :meth:`Graph.run` then spins for
``duration`` wall seconds (or until the plant's ``duration`` is done).

:class:`Processes` starts nodes as separate processes exactly as ``ros2 run`` does
(``<prefix>/lib/mr_adaptive_control/<exe>``, prefix from the ament index unless given) and
ends every one of them by PID; :class:`Probe` is the test side of such runs (a node in its own
context that records and publishes contract topics).

The package: ``graph.py`` (:class:`Graph`), ``runs.py`` (:func:`run_graph`), ``processes.py``
(:class:`Processes`, :class:`Probe`); the names below are its public API.
"""

from mr_adaptive_control.harness.graph import Graph, NODES, PACKAGE, TopicData
from mr_adaptive_control.harness.processes import end_process, live_threads, package_prefix
from mr_adaptive_control.harness.processes import Probe, Processes
from mr_adaptive_control.harness.runs import GraphRun, run_graph, simulate_graph

__all__ = ['end_process', 'Graph', 'GraphRun', 'live_threads', 'NODES', 'PACKAGE',
           'package_prefix', 'Probe', 'Processes', 'run_graph', 'simulate_graph', 'TopicData']
