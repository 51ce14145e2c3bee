"""Runtime and bringup: maglev CLI, bus (zenoh/rmw_zenoh wire format, in-process, rclpy), sim clock, lock-step scheduler, MCAP recording, replay."""

__version__ = "0.1.0"
