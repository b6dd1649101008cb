# Parameters of uvms_planner/planner_node (installed to share/uvms_planner/config/).
#   ros2 run uvms_planner planner_node --ros-args --params-file config/planner.yaml
planner_node:
  ros__parameters:
    use_sim_time: true  # time comes from /clock (uvms_sim/sim_node)
