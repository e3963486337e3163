"""
The benchmarks behind ``mrac bench``: lab tooling, measured and printed; nothing here asserts.

Modules, each depending only on those listed before it:

- :mod:`.host`: the machine meanwhile (CPU time, host steal) and the host settings the
  real-time rows may use (SCHED_FIFO, guest halt polling; the latter only on request);
- :mod:`.figures`: what the graph rows share: scenario, rate, start-up left out, latency
  statistics and the goals they are judged by;
- :mod:`.children`: child processes: their environment, the colcon install, ending them;
- :mod:`.floors`: plain-rclpy floors (ping-pong, 4-hop pipeline) measured beside the graph;
- :mod:`.lockstep`: lockstep graph speed;
- :mod:`.real_time`: the graph in real time, composed and as four processes;
- :mod:`.recorder`: recorder throughput, the bag writer's floor, bag bytes per second;
- :mod:`.tables`: the real-time table and its summary;
- :mod:`.graph`: the node-graph part of ``mrac bench`` within a time budget, and ``--series``;
- :mod:`.offline`: the offline loops and per-update costs;
- :mod:`.startup`: ``mrac bench --startup``;
- :mod:`.command`: ``mrac bench`` itself: runs the parts, writes the JSON.
"""
