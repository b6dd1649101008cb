# Parameters of uvms_sim/sim_node (installed to share/uvms_sim/config/).
#   ros2 run uvms_sim sim_node --ros-args --params-file config/sim.yaml
sim_node:
  ros__parameters:
    use_sim_time: false  # the simulator is the /clock source
    clock_rate_hz: 100.0  # /clock ticks per wall-clock second (Hz); 1 tick = 1/rate s
    # Actuators whose faults can be injected (/uvms/sim/faults/<name>/inject).
    actuator_names: [thruster_1, thruster_2, thruster_3, thruster_4,
                     thruster_5, thruster_6, thruster_7, thruster_8,
                     joint_1, joint_2, joint_3]
