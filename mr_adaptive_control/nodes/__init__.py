"""
The ROS 2 nodes of the graph: thin shells over ``mr_adaptive_control.core``.

One module per executable (``plant``, ``damper_identifier``, ``inverse_controller``,
``reference_controller``, ``lqg_controller``, ``constant_voltage``, ``graph``, ``recorder``,
``replay``); ``common`` holds what they share, ``builders`` maps their parameters to core
objects, ``intra`` delivers messages between nodes of one process and ``process`` starts and
stops the executables. ``graph.NODE_CLASSES`` is the table of the nodes that can be composed
in one process, which the ``graph`` executable and the harness build from.
"""
