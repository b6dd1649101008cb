# The paper's square at one feasible speed for every method (`auto_common`): each method's
# shortest period whose plan stays within the reserve of every actuator limit in every
# phase of the scenario's faults (lead-in and lead-out included) is found with the
# planner's `auto`, and every method runs at the longest of them, so the methods are
# compared on one path at one speed, as the paper does. Same faults (thrusters 1 and 5 at
# t = 6 s), noise and model error.
# Schema: docs/scenarios.md.
scenario:
  description: >
    Paper Sec. 3 square at one common feasible period (auto_common), 30 harmonics,
    thrusters 1 and 5 fail at t = 6 s, noise and 10 % model error.
  model: uvms.yaml
  methods: [udmp_partial, udmp_total, cmp]
  path:
    preset: square
    size_m: 2.0
    period_s: 10.0              # the requested period; `auto` stretches it
    harmonics: 30
  time_scaling: auto_common     # every method at the longest of their feasible periods
  allocation: fault_saturation
  # Lead-in from rest (0.15 of the period, about 5 s), one (stretched) period of the
  # square, lead-out to rest (half a period): the run ends with the plan. The short
  # lead-in puts the fault at 6 s into the periodic part, at full path speed, as in the
  # paper (6 s of its 10 s period); it does not lengthen the common period (the phases
  # after the fault bind: docs/planner.md).
  duration_periods: 1
  timing: lockstep
  noise: {enabled: true, seed: 1}
  model_error: {scale: 0.1, seed: 7}
  rates: {control_hz: 100.0, plant_hz: 1000.0}
  fault_detection_delay_s: 0.0
  events:
    - {at: 6.0, inject_fault: thruster_1}
    - {at: 6.0, inject_fault: thruster_5}
  planner:
    lead.in_periods: 0.15
