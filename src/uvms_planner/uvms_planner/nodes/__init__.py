"""The ROS side of the planner beside its node: message conversion (``messages``)."""
