"""lce_car_ros: a ROS 2 digital twin of a light-fuelled LCE-engined toy car.

The physics core (:mod:`lce_car_ros.core`) imports no ROS; the nodes in
:mod:`lce_car_ros.nodes` are thin adapters around it.
"""

__version__ = "0.1.0"
