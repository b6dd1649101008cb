# Parameters of uvms_allocator/allocator_node (installed to share/uvms_allocator/config/).
#   ros2 run uvms_allocator allocator_node --ros-args --params-file config/allocator.yaml
allocator_node:
  ros__parameters:
    use_sim_time: true  # time comes from /clock (uvms_sim/sim_node)
    # Actuators whose fault reports are served (/uvms/allocator/faults/<name>/report):
    # the paper's 8 thrusters and 3 joint actuators.
    actuator_names: [thruster_1, thruster_2, thruster_3, thruster_4,
                     thruster_5, thruster_6, thruster_7, thruster_8,
                     joint_1, joint_2, joint_3]
