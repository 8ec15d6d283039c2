"""The ROS 2 side of the twin: three nodes in lockstep over DDS, the composed ``sim``, and the
topic list (:mod:`.topics`). The arithmetic lives in :mod:`lce_car_ros.core.coupling`; see
docs/twin.md for topics, units, frames, QoS and the lockstep and parameter protocols."""
