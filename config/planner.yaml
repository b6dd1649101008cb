# Parameters of uvms_planner/planner_node (installed to share/uvms_planner/config/).
#   ros2 run uvms_planner planner_node --ros-args --params-file config/planner.yaml
# Every key is a ROS 2 parameter (scalars and homogeneous arrays; nested maps are dotted
# names). Core tests build PlannerConfig from this same file (PlannerConfig.from_yaml).
# Units SI, angles rad, frames world_ned / base_link_frd. Decisions: docs/planner.md.
planner_node:
  ros__parameters:
    use_sim_time: true  # time comes from /clock (uvms_sim/sim_node)

    # udmp_partial (Case I: a band moves its subsystem and every faster one),
    # udmp_total (Case II: each band only its own subsystem), cmp (baseline: straight
    # segments with parabolic blends, plain pseudoinverse, no bands, no drag term).
    method: udmp_partial
    # Vehicle-manipulator model file: a bare name is looked up in share/uvms_model/config
    # (then share/uvms_planner/config), anything else is a path. Read-only in the node.
    model_config: uvms.yaml

    # configured: plan from initial_q (deterministic for a scenario; default).
    # measured: wait for the first /uvms/state/odometry + /uvms/state/joints and plan
    # from them. ~/replan always plans from the latest measured state.
    initial_state_source: configured
    # Initial generalized coordinates q = [x, y, z, roll, pitch, yaw, joint_1..joint_n]
    # (m, rad; world_ned, ZYX Euler). Default: vehicle at the origin, level; the bent arm
    # of NOTES.md (end effector 2.6 m ahead, 0.9 m below the hull centre), which keeps
    # clear of the straight-arm singularity on the square.
    initial_q: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1.6, -0.4]
    # Sim time of the plan's first point (s); the trajectory's header stamp. A replan is
    # stamped with the time it was made. -1: the sim time at which the plan is ready (the
    # installed default: in real time the clock runs while auto plans, 10-60 s; the plan
    # starts at rest at initial_q). uvms run sets 0 (lockstep waits for the plan).
    start_time: -1.0
    periods: 3                 # number of path periods planned (1..1000)
    internal_rate_hz: 1000.0   # integration rate of the dense plan (Hz; paper-scale: 1 kHz)
    # Rate of the points in /uvms/reference/joint_trajectory (Hz). The allocator samples
    # them with a quintic Hermite interpolation; at 50 Hz the resampled plan stays within
    # about 1e-6 m of the dense one (test_planner_trajectory.py). 3 periods of 10 s:
    # 1501 points x 9 coordinates x (q, qd, qdd, effort) = about 440 kB per message.
    output_rate_hz: 50.0
    harmonics: 30              # truncation order p1 of the Fourier series (paper: 30)

    path:
      # square (Eqs. 26-28), rectangle, circle, figure_eight (lemniscate of Gerono),
      # depth_square (the square in the vertical x-z plane: depth motion), waypoints.
      preset: square
      size: 1.0                # k (m): half side of the square / radius of the circle
      aspect: 0.5              # rectangle: y half side = aspect * size; figure_eight width
      depth_amplitude: 0.5     # depth_square: z half side (m)
      # 2L (s); paper: L = 5 s (10 s, infeasible). Installed: 24 s, where time_scaling
      # auto finds the fault-free plan feasible at its first trial (planned in seconds).
      period: 24.0
      # Placement relative to the initial end-effector pose: start = the fitted path's
      # first point (t = 0) is the initial end-effector pose; center = the path's mean is
      # the initial end-effector pose plus offset.
      anchor: start
      offset: [0.0, 0.0, 0.0]  # m, world_ned (anchor: center only)
      # Task coordinates the path constrains (rows of J); the others are free.
      coordinates: ["x", "y", "z"]   # quoted: a bare y is a YAML 1.1 boolean for rcl
      # Timed waypoints (preset: waypoints): t strictly increasing from 0 and below
      # period; one array per entry of coordinates, path-local (m, rad), relative to the
      # anchor; linear in time between waypoints, closing back to the first one.
      # Example (a triangle in 12 s with path.period: 12.0):
      # waypoints:
      #   t: [0.0, 4.0, 8.0]
      #   x: [0.0, 1.0, 0.0]
      #   y: [0.0, 0.5, 1.0]
      #   z: [0.0, 0.0, 0.0]

    subsystems:
      # Subsystems from the slowest to the fastest natural frequency; each band of
      # harmonics r / 2L goes to the slowest subsystem whose frequency is >= r / 2L.
      names: [vehicle, arm]
      vehicle:
        # Coordinates it moves. Roll and pitch are not among them (zero inverse weight in
        # every band): rotating the vehicle is the cheapest end-effector motion in a
        # norm that mixes m and rad, and plans then rolled the hull 7-14 deg against its
        # hydrostatic restoring; level plans need no attitude feed-forward (docs).
        coordinates: ["x", "y", "z", "yaw"]
        natural_frequency_hz: 0.15   # paper Sec. 3.1
        damping_ratio: 0.7           # paper silent: a well-damped heavy hull (choice)
        kappa: 0.002                 # drag null-space gain of its band (1/kg), Sec. 2.4;
        # 0.002: -9 % plan drag energy (Case I), -7 % (Case II), path unchanged (docs)
      arm:
        coordinates: ["joints"]      # 'joints' = every joint of the model
        natural_frequency_hz: 1.5    # paper: 10 x the vehicle
        damping_ratio: 0.5           # paper silent (choice)
        kappa: 0.002                 # 1/kg

    weights:
      # h_i = (2 zeta_i)^damping_exponent (0 = the paper's unity weights).
      damping_exponent: 1.0
      # Characteristic length (m) of the rotations (yaw and the joints): a rotation rate
      # costs as much as the speed of a point this far from its axis (docs/planner.md).
      # 1 m = the paper's unit weights; the link length of the paper's arm.
      rotation_length: 1.0

    drag:
      enabled: true              # null-space drag term -kappa grad p (Sec. 2.4); not in cmp
      # grad p = dp/dqdot + position_gradient_time * dp/dq (s); the paper sums the two
      # with unit weight; 0 keeps the velocity gradient only (cheaper, see docs).
      position_gradient_time: 0.0
      gradient_rate_hz: 200.0    # rate at which the drag gradient is re-evaluated (Hz)

    posture:
      # Null-space pull back to the initial configuration, phidd += -stiffness (q - q0)
      # - damping qdot_j: keeps the plan periodic (NOTES.md). 1/s^2 and 1/s.
      stiffness: 2.0             # 1/s^2
      damping: 3.0               # 1/s

    clik:
      # Closed-loop inverse kinematics on the summed reference (Hz): Kp = w^2, Kd = 2 w,
      # w = 2 pi frequency. Removes the integration drift of FK(q_d).
      frequency: 20.0
      # Slow feedback of each band's task-velocity share onto its own harmonics (Hz):
      # returns content that reassignment moved between bands and that would otherwise
      # drift (the plan would not be periodic). 0 switches it off.
      band_exchange_frequency: 0.05

    realizability:
      # reassign: a band's unrealizable task content goes to the next slower band (the
      # reference stays on the requested path); filter: it is removed (the published
      # task path is the realizable one). Either way the amounts are reported.
      policy: reassign
      rank_tolerance: 0.001      # singular values below this x the largest count as lost

    singularity:
      # Singularity robustness (docs/planner.md). s = smallest retained singular value of
      # a band's J W^-1/2 (m/rad for unit weights; the paper's bent arm starts at 0.82,
      # the lateral arm of uvms_lateral_arm.yaml at 0.63).
      # Damped least squares in every band (Chiaverini 1997, after Nakamura & Hanafusa
      # 1986): lambda^2 = (1 - (s/threshold)^2) max_damping^2 below the threshold; the
      # task acceleration damping withholds is reassigned/removed and reported.
      damping_threshold: 0.15    # m/rad; 0 switches damping off
      max_damping: 0.1           # lambda_max (m/rad): the damped inverse stays below 1/(2 lambda)
      # Avoidance: null-space gradient of V = gain/2 (1 - s/threshold)^2 on the fastest
      # band's s (the arm), active below the threshold: the slower bands' null space
      # moves the arm away from its singularity while they keep the task.
      avoidance_threshold: 0.8   # m/rad; a wide, gentle band (a narrow one needs a stiff push)
      avoidance_gain: 5.0        # rad^2/s^2; 0 switches the avoidance off
      gradient_rate_hz: 200.0    # rate at which d s/dq is re-evaluated while active (Hz)

    lead:
      # Planned start and end: the path phase rate sdot ramps 0 -> 1 (lead-in, from rest
      # at the initial state) and 1 -> 0 (lead-out, to rest) with a quintic smoothstep
      # (C2). Durations in path periods; 0 switches a ramp off (the plan then starts at
      # full path speed / ends moving). The ramp's extra task acceleration x'(s) sddot
      # peaks at 15/8 v_max / D: at D = T/2 that is 3.75 v/T, 0.6 of the fundamental's
      # own peak acceleration 2 pi v/T, so the lead-in asks less than the periodic part
      # (docs/planner.md, "Planned start and end").
      in_periods: 0.5            # D_in / T (-)
      out_periods: 0.5           # D_out / T (-)

    level:
      # Bound on the plan's vehicle roll and pitch (rad; 0.0524 = 3 deg) and what a plan
      # beyond it gets: warn (diagnostics WARN, summary level_ok false) or refuse.
      max_roll_pitch: 0.0524     # rad
      policy: warn               # warn | refuse

    time_scaling:
      # none: plan at path.period. auto: stretch the period to the shortest one whose
      # plan keeps every actuator within limit_fraction of its limit in every phase of
      # the availability below, lead-in and lead-out included.
      # The installed default (auto from path.period 24 s, no faults scheduled) plans a
      # feasible path, so the by-hand path of the README tracks it.
      mode: auto
      # Reserve for what the plan's feed-forward does not contain. The demand already
      # holds the worst of the model-error ensemble and the lag lead (feasibility.*);
      # the remaining 0.2 is the feedback's share (noise, disturbance, tracking
      # errors: docs/planner.md "Reserve").
      limit_fraction: 0.8        # (0, 1]
      max_scale: 8.0             # longest period tried = max_scale x path.period
      tolerance: 0.02            # relative accuracy of the chosen period
      # The search scans periods upward from path.period in steps of x (1 + scan_step)
      # and bisects the first interval with a feasible end (demand is not monotonic in
      # the period: the band split jumps). Every scanned shorter period is infeasible; a
      # feasible window narrower than one step can be missed (docs/planner.md).
      scan_step: 0.05            # relative (-), >= tolerance

    feasibility:
      rate_hz: 100.0             # samples per second of the feasibility report (Hz)
      # Actuator availability over time (the scenario's faults; uvms run fills them from
      # its inject_fault / restore / efficiency events): parallel arrays, sim time (s),
      # actuator name, efficiency from then on (0 failed .. 1 healthy; an actuator at e
      # produces e x its command, the command keeps its limits). Not set: healthy (rcl's
      # params-file parser refuses empty arrays, so the default is left out). Example:
      # faults:
      #   times: [6.0, 6.0]                     # s, sim time
      #   actuators: [thruster_1, thruster_5]   # names (config/uvms.yaml)
      #   efficiencies: [0.0, 0.0]              # 0..1
      # scheduled: check each phase between availability changes with the actuators it
      # has; worst_bracket: check the whole plan without each bracket in turn (thrusters
      # k and k+4 share a bracket, config/uvms.yaml), ignoring the schedule.
      availability: scheduled    # scheduled | worst_bracket
      # Model error: the demand is the worst over the model and `size` perturbed copies
      # (UvmsModel.perturbed(scale, seed + i)); 10 % as in the paper's scenario.
      ensemble:
        size: 3                  # perturbed models besides the nominal one
        scale: 0.1               # relative parameter error (-)
        seed: 11                 # seed of the first copy
      # Actuator lag the controller compensates (its command is tau + T_c dtau/dt): the
      # plant's thruster time constant (config/sim.yaml, Yoerger model: 0.1 s) and joint
      # actuator lag (0.02 s). 0 switches the lead off.
      lag:
        thruster_time_constant: 0.1   # s
        joint_time_constant: 0.02     # s
      # Min-max LP bound (scipy HiGHS, about 1 ms per sample) on the final plan: off by
      # default (a 96 s plan costs 10-40 s of LPs before the node publishes); uvms run
      # switches it on for the scenario reports.
      bound_lp: false            # true: evaluate the LP

    cmp:
      blend_fraction: 0.2        # parabolic blend time / shortest segment time
      vertices: 64               # polygon vertices for smooth paths (circle, figure_eight)
