# Parameters of uvms_allocator/allocator_node (installed to share/uvms_allocator/config/).
#   ros2 run uvms_allocator allocator_node --ros-args --params-file config/allocator.yaml
# Every choice is explained in docs/allocator.md. Coordinates: x, y, z, roll, pitch, yaw,
# joint_1..3; actuators: thruster_1..8, joint_1..3.
allocator_node:
  ros__parameters:
    use_sim_time: true  # time comes from /clock (uvms_sim/sim_node)
    model_config: uvms.yaml   # share/uvms_model/config/uvms.yaml (the controller's model)
    actuator_names: [thruster_1, thruster_2, thruster_3, thruster_4,
                     thruster_5, thruster_6, thruster_7, thruster_8,
                     joint_1, joint_2, joint_3]
    # 100 Hz: >= 30x the highest closed-loop pole (8 rad/s = 1.3 Hz) and the plan's
    # highest harmonic (r = 30 at L = 5 s: 3 Hz); ZOH delay T/2 = 5 ms costs 2.3 deg of
    # phase at 1.3 Hz. The simulator publishes state at the same rate.
    control_rate_hz: 100.0
    allocation: weighted      # weighted | baseline (plain pinv of the generalized force + clip)
    # Triple pole at -omega per coordinate: K1 = 3 w, K2 = 3 w^2, K3 = w^3 (Hurwitz).
    # omega (rad/s): x, y, z, yaw 1.0 (vehicle 0.15 Hz = 0.94 rad/s); roll, pitch 2.0
    # (attitude held stiffer); joints 8.0 (arm 1.5 Hz = 9.4 rad/s).
    gains:
      k1: [3.0, 3.0, 3.0, 6.0, 6.0, 3.0, 24.0, 24.0, 24.0]          # 1/s
      k2: [3.0, 3.0, 3.0, 12.0, 12.0, 3.0, 192.0, 192.0, 192.0]     # 1/s^2
      k3: [1.0, 1.0, 1.0, 8.0, 8.0, 1.0, 512.0, 512.0, 512.0]       # 1/s^3
    # Nested saturation K2 sat(e' + K3/K2 sat(e)): linear law for small errors, bounded
    # catch-up for large ones (no outer-loop windup).
    error_limits:
      position: [0.5, 0.5, 0.5, 0.3, 0.3, 0.5, 0.5, 0.5, 0.5]      # m, rad
      velocity: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 1.0, 1.0, 1.0]      # m/s, rad/s
    saturation:
      c: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]   # C_i of Eq. 18 (N, N m)
    # Priority allocation beyond the limits: roll and pitch (acceleration rows) first.
    priority_weights: [1.0, 1.0, 1.0, 1000.0, 1000.0, 1.0, 1.0, 1.0, 1.0]
    rank_tolerance: 1.0e-6    # relative eigenvalue of S eta Gamma eta^T S: damped and lost below
    regularization: 1.0e-6    # relative weight of the thrust change (strict convexity)
    blend_time: 1.0           # s, C3 blend into a new plan
    safe_output: zero_rate    # zero_rate | zero_command
    max_state_age: 0.1        # s, 10 control periods
    reported_efficiency: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    model_error:
      scale: 0.0              # the paper's 10 %: 0.1 (controller model = perturbed(0.1, seed))
      seed: 0
