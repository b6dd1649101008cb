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
    # Checked at load as a sampled loop with the gains and the actuator lag (docs/
    # allocator.md "Sampled-data stability"): the default gains need >= 13.7 Hz.
    control_rate_hz: 100.0
    allocation: weighted      # weighted | baseline (plain pinv of the generalized force + clip)
    # Triple pole at -omega per coordinate: K1 = 3 w, K2 = 3 w^2, K3 = w^3 (Hurwitz).
    # omega (rad/s): x, y, z, yaw, roll, pitch 2.0; joints 8.0 (arm 1.5 Hz = 9.4 rad/s).
    # The law is model-based (it cancels the modelled dynamics), so the vehicle's own
    # natural frequency (0.15 Hz = 0.94 rad/s) does not bound omega; the thrusters' lag,
    # compensated below, and the noise do. 2.0 against 1.0 for x, y, z, yaw: CMP 3.5 ->
    # 2.8 cm, Case I 0.78 -> 0.68 cm RMS on paper_square_feasible (docs/allocator.md).
    gains:
      k1: [6.0, 6.0, 6.0, 6.0, 6.0, 6.0, 24.0, 24.0, 24.0]          # 1/s
      k2: [12.0, 12.0, 12.0, 12.0, 12.0, 12.0, 192.0, 192.0, 192.0] # 1/s^2
      k3: [8.0, 8.0, 8.0, 8.0, 8.0, 8.0, 512.0, 512.0, 512.0]       # 1/s^3
      k0: [1.6, 1.6, 1.6, 1.6, 1.6, 1.6, 409.6, 409.6, 409.6]       # 1/s^4 (integral)
    # Nested saturation K2 sat(e' + K3/K2 sat(e)): linear law for small errors, bounded
    # catch-up for large ones (no outer-loop windup).
    error_limits:
      position: [0.5, 0.5, 0.5, 0.3, 0.3, 0.5, 0.5, 0.5, 0.5]      # m, rad
      velocity: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 1.0, 1.0, 1.0]      # m/s, rad/s
    saturation:
      c: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]   # C_i of Eq. 18 (N, N m)
    # Integral action (1/s^4): K0 = 0.1 omega^4 (quartic Hurwitz; slow poles -0.32 omega,
    # -0.18 omega); the integral cancels at most max_bias of acceleration (anti-windup).
    integral:
      max_bias: [0.1, 0.1, 0.1, 0.2, 0.2, 0.1, 2.0, 2.0, 2.0]      # m/s^2, rad/s^2
    # Strict priority beyond the limits: roll/pitch, then the joints' own torques, then
    # x, y, z, yaw. How far (N m) a joint may leave its own torque to help roll/pitch:
    arm_assist: [0.0, 0.0, 0.0]
    rank_tolerance: 1.0e-6    # relative eigenvalue of S eta Gamma eta^T S: damped and lost below
    regularization: 1.0e-6    # relative weight of the thrust change (strict convexity)
    # New plan: no blend if it starts at the held reference (within blend_tolerance);
    # else a C3 blend of at least blend_time, long enough to keep its peak acceleration
    # within blend_acceleration (docs/allocator.md).
    # The plan the law tracks, through a centred box filter of this width (s): an
    # acceleration step between two knots (CMP's corners) becomes a jerk of at most
    # |da| / width instead of the quintic Hermite's impulse (1.875 |da| / 20 ms), which
    # the third-order law fed forward (docs/allocator.md "Reference box filter"). 0: off.
    reference_box_s: 0.04
    blend_time: 1.0           # s
    blend_tolerance: 0.02     # m, rad (and m/s, rad/s)
    # a quarter of what all actuators give per coordinate at the rest pose (sum |eta| F_max)
    blend_acceleration: [0.3, 0.15, 0.15, 0.8, 0.6, 0.45, 2.0, 4.0, 8.0]  # m/s^2, rad/s^2
    safe_output: zero_rate    # zero_rate (hold the last command) | zero_command
    # Before the first plan: hold (regulate the first measured state at rest with the
    # model-based law, gravity/buoyancy compensated, within the limits; the plan is then
    # blended in from it) | wait (command nothing: a lockstep simulator waits, sim time
    # stands still). hold: the real-time path does not sag while the planner plans
    # (docs/allocator.md "Before the first plan").
    before_plan: hold
    max_state_age: 0.1        # s, 10 control periods
    future_tolerance: 0.25    # s, a state stamped later than the node clock + this is refused
    state_timeout: 0.5        # s steady clock: watchdog, then the safe output until states return
    min_efficiency: 0.001     # a reported efficiency below this counts as failed (command 0)
    # The plant's actuator dynamics (config/sim.yaml; a test checks they agree), predicted
    # and inverted one period ahead so the actuators follow the law's effort.
    actuator_dynamics:
      compensate: true
      max_lead: 0.5           # |command - aimed effort| <= half the half range (200 N at 400 N)
      # The command is the effort plus the linear lead tau(y) fdot of its low-passed rate
      # (tau the actuator's own time constant, Yoerger at most 0.5 s): noise in the
      # effort is not amplified near zero thrust (issue 24; 0: the one-period inverse,
      # which chattered +-100 N on the vertical thrusters). docs/allocator.md.
      lead_filter_s: 0.15     # s
      thrusters:
        model: yoerger        # yoerger | first_order | ideal
        yoerger:              # Yoerger, Cooke & Slotine 1990 (IEEE J. Oceanic Eng. 15(3))
          alpha: [0.064]                 # 1/rad, one or per thruster
          thrust_coefficient: [0.0162]   # N s^2/rad^2
        first_order:
          time_constant_s: [0.1]         # s
        # Command-rate limit (N/s, one or per thruster). Source: the thruster model (no
        # datasheet in this repository): the fastest thrust change the Yoerger model
        # itself makes within the limits F, y' = 2 alpha |Omega| (u - y) at |y| = F and
        # u = -y: 4 alpha F^1.5 / sqrt(C_t) = 16090 N/s at 400 N, 5689 N/s at 200 N: a
        # command that changes faster than the thrust ever can is not one the thrust
        # follows (the chatter of issue 24; docs/allocator.md "Command-rate limit").
        command_rate: [16090.0, 16090.0, 16090.0, 16090.0, 5689.0, 5689.0, 5689.0, 5689.0]
      joints:
        model: first_order    # first_order | ideal
        time_constant_s: [0.02]          # s, one or per joint
        # N m/s, one or per joint; source: the first-order model, 2 F / tau (the fastest
        # output change within the limits F = 200, 100, 50 N m, tau 0.02 s)
        command_rate: [20000.0, 10000.0, 5000.0]
    reported_efficiency: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    model_error:
      scale: 0.0              # the paper's 10 %: 0.1 (controller model = perturbed(0.1, seed))
      seed: 0
