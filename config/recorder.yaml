# Parameters of uvms_bringup/recorder_node (installed to share/uvms_bringup/config/).
#   ros2 run uvms_bringup recorder_node --ros-args --params-file config/recorder.yaml
recorder_node:
  ros__parameters:
    use_sim_time: true  # time comes from /clock (uvms_sim/sim_node)
