# The paper's square with the planner's `auto` time scaling: the period is stretched to the
# shortest one whose plan stays within a fraction of every actuator limit (the path's
# geometry unchanged), so the methods are compared on what they do rather than on how they
# saturate. Same faults (thrusters 1 and 5 at t = 6 s), noise and model error.
# Schema: docs/scenarios.md.
scenario:
  description: >
    Paper Sec. 3 square with auto time scaling (feasible plan), 30 harmonics,
    thrusters 1 and 5 fail at t = 6 s, noise and 10 % model error.
  model: uvms.yaml
  methods: [udmp_partial, udmp_total, cmp]
  path:
    preset: square
    size_m: 2.0
    period_s: 10.0              # the requested period; `auto` stretches it
    harmonics: 30
  time_scaling: auto
  allocation: fault_saturation
  # One (stretched) period: the whole square, with the faults early in it.
  duration_periods: 1
  timing: lockstep
  noise: {enabled: true, seed: 1}
  model_error: {scale: 0.1, seed: 7}
  rates: {control_hz: 100.0, plant_hz: 1000.0}
  fault_detection_delay_s: 0.0
  events:
    - {at: 6.0, inject_fault: thruster_1}
    - {at: 6.0, inject_fault: thruster_5}
