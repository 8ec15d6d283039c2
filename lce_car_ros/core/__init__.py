"""ROS-free physics core: parameter schema, model equations, solvers, metrics."""
