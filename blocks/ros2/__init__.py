"""ROS 2 over DDS (Cyclone DDS, no ROS installation): message types, sources, sinks, the safety gate."""
