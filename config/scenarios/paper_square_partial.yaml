# The feasible paper square with a partial fault instead of the paper's: thruster 2
# produces half its commanded thrust from t = 6 s (the plant scales the output; the
# allocator, told at once, scales that actuator's column: docs/allocator.md). Otherwise
# as paper_square_feasible.yaml (common period, noise, model error). Schema:
# docs/scenarios.md.
scenario:
  description: >
    Paper Sec. 3 square at the common feasible period of the three methods, 30 harmonics,
    thruster 2 at 50 % efficiency from t = 6 s (reported to the allocator at once), noise
    and 10 % model error.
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
    - {at: 6.0, efficiency: {actuator: thruster_2, value: 0.5}}
    - {at: 6.0, report_efficiency: {actuator: thruster_2, value: 0.5}}
  planner:
    lead.in_periods: 0.15
