"""Distributed runtime: how nodes run, whatever they compute.

* :mod:`~maglev_runtime.bus` - one bus interface, backends Zenoh (rmw_zenoh wire format),
in-process, rclpy;
* :mod:`~maglev_runtime.lockstep` - a node's phases driven in lock step;
* :mod:`~maglev_runtime.executor` - the one loop that drives nodes, in every mode;
* :mod:`~maglev_runtime.clock` - the sim clock node: discovery barrier, grants, failure detection;
* :mod:`~maglev_runtime.recording` - rosbag2 MCAP writer, lock-step recorder, reader, player;
* :mod:`~maglev_runtime.heap` - a process's end without the interpreter's final collections.
"""
