# Parameters of uvms_sim/sim_node (installed to share/uvms_sim/config/); docs/sim.md.
#   ros2 run uvms_sim sim_node --ros-args --params-file config/sim.yaml
# Read by uvms_sim.SimConfig.from_yaml as well (the in-process harness), so both agree.
sim_node:
  ros__parameters:
    use_sim_time: false  # the simulator is the /clock source
    model_config: uvms.yaml  # the plant's model (share/uvms_model/config/ or a path)
    # Actuators (model order: thrusters, then joints); fault services per name.
    actuator_names: [thruster_1, thruster_2, thruster_3, thruster_4,
                     thruster_5, thruster_6, thruster_7, thruster_8,
                     joint_1, joint_2, joint_3]
    plant_rate_hz: 1000.0   # Hz, integration step 1 ms (RK4 converged: docs/sim.md)
    control_rate_hz: 100.0  # Hz, state publication = command hold; equal to the allocator's
    integrator: rk4         # rk4 | heun | euler (the last two for convergence studies)
    thrusters:
      model: yoerger        # yoerger | first_order | ideal
      yoerger:              # Yoerger, Cooke & Slotine 1990 (IEEE J. Oceanic Eng. 15(3))
        alpha: 0.064                # 1/rad, per thruster or one for all: 0.1 s at full thrust
        thrust_coefficient: 0.0162  # N s^2/rad^2: 400 N at 157 rad/s (25 rev/s)
      first_order:
        time_constant_s: 0.1        # s, per thruster or one for all
    joints:
      model: first_order    # first_order | ideal (motor current loop)
      time_constant_s: 0.02 # s, per joint or one for all
    noise:                  # paper Sec. 3: linear mean 1.0 mm, sd 1.0 mm; angular 0.01/0.05 deg
      enabled: true
      seed: 0
      position_mean_m: 0.001
      position_sd_m: 0.001
      angle_mean_rad: 0.000174533   # 0.01 deg
      angle_sd_rad: 0.000872665     # 0.05 deg
      linear_velocity_mean_mps: 0.001
      linear_velocity_sd_mps: 0.001
      angular_velocity_mean_radps: 0.000174533
      angular_velocity_sd_radps: 0.000872665
    model_error:
      mode: nominal         # nominal | perturbed (UvmsModel.perturbed(scale, seed))
      scale: 0.1            # paper: 10 % between controller model and plant
      seed: 1
    current:                # world_ned, m/s: velocity + amplitude sin(2 pi t / period)
      velocity_ned: [0.0, 0.0, 0.0]
      amplitude_ned: [0.0, 0.0, 0.0]
      period_s: 600.0
    # Initial state: vehicle at the origin, level; arm bent (1.0, -1.6, -0.4) rad.
    initial_q: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1.6, -0.4]
    initial_w: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Partial faults: 1 healthy, 0 failed (ros2 param set at run time).
    actuator_efficiency: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    timing_mode: lockstep   # lockstep (deterministic, as fast as the graph) | realtime
    realtime_factor: 1.0    # realtime: sim seconds per wall second
    realtime:
      start_paused: false   # realtime: sim time held at 0 until /sim_node/resume (uvms run)
    lockstep:
      timeout_s: 1.0        # s wall, then the period runs on command_timeout.action
      first_command_timeout_s: 600.0  # s wall, the same for the first command (start-up)
      resend_interval_s: 0.1  # s wall, state re-published while waiting
      # pause_times_s: [6.0]  # s sim: pause until /sim_node/resume (scenario events)
    # The controller falls silent (lockstep: no command within lockstep.timeout_s, a missed
    # deadline; realtime: none for realtime_s of sim time): `hold` the last command (a
    # simulation keeps going through one late answer) or `zero` every actuator (what a
    # thruster driver's own watchdog does on a vehicle). Counted in missed_deadlines.
    command_timeout:
      action: hold
      realtime_s: 0.2
    fault_report: true            # health monitor reports to /uvms/allocator/faults/*/report
    fault_detection_delay_s: 0.0  # s sim, 0 = the paper's instant knowledge
    fault_flag_below: 0.5         # efficiency below which the driver flags a fault
    marker_rate_hz: 10.0          # Hz sim time, /uvms/visualization/markers (0: off)
    marker_wall_rate_hz: 10.0     # Hz wall time: at most this often (0: no limit)
    autostart: true               # configure + activate at start (false: lifecycle by hand)
