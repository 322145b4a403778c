"""The ``ros2`` process: vinenav beside a ROS 2 robot through ``zenoh-bridge-ros2dds``."""
