# A volume relative to an entity's canonical link (REP 103); TYPE_EMPTY means unbounded.
uint8 TYPE_EMPTY       = 0     # no points
uint8 TYPE_BOX         = 1     # two points: opposite corners of an axis-aligned box
uint8 TYPE_CONVEX_HULL = 2     # at least three non-collinear points
uint8 TYPE_SPHERE      = 3     # points[0] the centre, points[1].x the radius

uint8 type
geometry_msgs/Vector3[] points
