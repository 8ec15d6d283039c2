"""rosbag2 MCAP bags: writing (crash-safe), reading with CRC checks, repair. ROS-free."""
