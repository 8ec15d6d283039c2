# Ground-truth pose, twist and acceleration of an entity.
std_msgs/Header header                  # frame of pose and twist (empty: world) and time
geometry_msgs/Pose pose
geometry_msgs/Twist twist               # in header.frame_id
geometry_msgs/Accel acceleration        # the same convention
