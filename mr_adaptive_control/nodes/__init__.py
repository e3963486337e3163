"""
The ROS 2 nodes of the graph: thin shells over ``mr_adaptive_control.core``.

One module per executable (``plant``, ``damper_identifier``, ``inverse_controller``,
``reference_controller``, ``lqg_controller``, ``constant_voltage``, ``graph``, ``recorder``,
``replay``). What they share: ``managed`` (the lifecycle), ``sample_node`` (the controllers'
base), ``assembler`` (samples of one stamp), ``diagnostics``, ``parameters`` (the schema's rows
as ROS parameters), ``intra`` (delivery between nodes of one process), ``runner`` and
``process`` (how an executable runs, starts and stops). ``graph.NODE_CLASSES`` is the table of
the nodes that can be composed in one process, which the ``graph`` executable and the harness
build from.
"""
