"""Seeing the twin: the car as frames, a URDF, markers, ROS messages and pictures (no ROS).

* :mod:`~lce_car_ros.scene.geometry`: the car's sizes in metres from the parameters and scales;
* :mod:`~lce_car_ros.scene.state`: one instant of the car (:class:`CarState`), from a recorded run;
* :mod:`~lce_car_ros.scene.frames`: the REP 105 transforms of a state (odom → base_link → wheel → tube_i);
* :mod:`~lce_car_ros.scene.urdf`: the robot description (body, wheels, turntable with n tubes);
* :mod:`~lce_car_ros.scene.markers`: what a URDF cannot show (temperature colours, balls, ropes,
  the lit zone, a label), on the colour scale of :mod:`~lce_car_ros.scene.colours`;
* :mod:`~lce_car_ros.scene.messages`: all of it as CDR bytes of tf2_msgs/TFMessage,
  std_msgs/String and visualization_msgs/MarkerArray (:mod:`~lce_car_ros.scene.cdr` packs the
  per-exchange ones directly), and :func:`scene_records` for recorders;
* :mod:`~lce_car_ros.scene.render`: the side view drawn with matplotlib, and the animation;
* :mod:`~lce_car_ros.scene.render3d`: a depth-tested 3D still from the URDF, /tf, the markers and
  the layout's 3D panel, drawn by the z-buffer of :mod:`~lce_car_ros.scene.raster`;
* :mod:`~lce_car_ros.scene.outcome`: the label's pattern and v̄, as ``lce-car analyze`` finds them.

See docs/visualization.md.
"""
