"""
Bags: rosbag2-compatible MCAP recording, reading, repair and info, without rosbag2.

Design note: the modules that read, write, repair and analyse bags (``reader``, ``writer``,
``mcap_file``, ``msgdefs``, ``info``, ``repair``, ``series``, ``excitation``, ``identify``,
``offline``, ``report``) import no ROS package, so the offline tools (``mrac bag info``, ``mrac
bag repair``, ``mrac report``) work without ROS (``test/test_layers.py`` imports them with ROS
blocked; ``identify``, ``offline`` and the uncontrolled reference of ``report`` still take
parameter defaults or the contract's QoS from the ROS layer when they run). ``samples``
(synthetic bags of the contract's topics, for tests) and ``robustness`` read the contract,
``commands`` (the ``mrac`` verbs) imports the recorder and replay nodes when one of them runs;
the ROS side lives in ``mr_adaptive_control.nodes.recorder`` and
``mr_adaptive_control.nodes.replay``. The shipped example bags are made by
``mr_adaptive_control.shipped_bags`` (through the node graph). The functions
the CLI calls, each raising ``BagError`` (or ``ReplayError``/``RecorderError``) whose ``str()`` is
one line for the user:

- ``open_bag(path, warn=None) -> Bag`` (``.topics``, ``.messages(topics, start_ns)``,
  ``.custom_data``, ``.warnings``)
- ``bag_info(path, warn=None) -> dict`` and ``format_info(info) -> str``
- ``repair(path, out=None, warn=None) -> str`` (path of the repaired copy)
- ``mr_adaptive_control.nodes.replay.replay(bag, rate=1.0, start=0.0, topics=None,
  remap=None, loop=False, clock=False, ...) -> {topic: count}``
- ``mr_adaptive_control.nodes.recorder.record(out, topics=None, duration=None,
  custom_data=None, ...) -> {topic: count}``
"""

from mr_adaptive_control.bag.info import bag_info, format_info
from mr_adaptive_control.bag.reader import Bag, BagError, open_bag
from mr_adaptive_control.bag.repair import repair
from mr_adaptive_control.bag.writer import BagWriteError, BagWriter

__all__ = ['Bag', 'BagError', 'BagWriteError', 'BagWriter', 'bag_info', 'format_info',
           'open_bag', 'repair']
