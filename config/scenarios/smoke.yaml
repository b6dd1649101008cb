# A short run for tests and a first look: 2 s (a 1 s lead-in, then the square) at a slow period
# (40 s, within the limits), with a fault, a partial fault and a restore. Schema:
# docs/scenarios.md.
scenario:
  description: Short smoke run (tests), fault, restore and partial efficiency events.
  model: uvms.yaml
  methods: [udmp_partial]
  path:
    preset: square
    size_m: 2.0
    period_s: 40.0
    harmonics: 30
  time_scaling: none
  allocation: fault_saturation
  # 1 s of lead-in (planner override below) and 1 s (0.025 periods) of the square: 2 s.
  duration_periods: 0.025
  planner:
    lead: {in_periods: 0.025}
  timing: lockstep
  noise: {enabled: true, seed: 3}
  model_error: {scale: 0.0, seed: 7}
  rates: {control_hz: 100.0, plant_hz: 1000.0}
  fault_detection_delay_s: 0.0
  events:
    - {at: 0.5, inject_fault: thruster_1}
    - {at: 1.0, efficiency: {actuator: thruster_2, value: 0.5}}
    - {at: 1.0, report_efficiency: {actuator: thruster_2, value: 0.5}}
    - {at: 1.5, restore: thruster_1}
