# The paper's Section 3, literally: a 2 m square (k = 1 m) in the horizontal plane, period
# 2L = 10 s (L = 5 s), Fourier series truncated at r = p1 = 30; thrusters 1 and 5 (one
# bracket) stop at t = 6 s; sensor noise and 10 % model error as in the paper.
# The planner's feasibility report shows this plan is far beyond the actuator limits
# (docs/planner.md): the run shows what each method does with a demand it cannot meet.
# Schema: docs/scenarios.md.
scenario:
  description: >
    Paper Sec. 3 as printed: 2 m square at L = 5 s, 30 harmonics, thrusters 1 and 5
    fail at t = 6 s, noise and 10 % model error.
  model: uvms.yaml              # the paper's vehicle and 3-link planar arm
  methods: [udmp_partial, udmp_total, cmp]
  path:
    preset: square
    size_m: 2.0                 # side (k = 1 m), paper Sec. 3.1
    period_s: 10.0              # 2L, paper Sec. 3.1
    harmonics: 30               # p1, paper Sec. 3.1
  time_scaling: none            # the literal period
  allocation: fault_saturation  # Eqs. 15-23; `baseline` = pseudoinverse + clipping
  # One period (the paper's figures cover one, 10 s) after the planned lead-in from rest
  # (5 s) and before the lead-out (5 s): 20 s; the faults at 6 s fall 1 s after the lead-in.
  duration_periods: 1
  timing: lockstep              # deterministic, as fast as the graph allows
  noise: {enabled: true, seed: 1}          # paper: 1.0 +- 1.0 mm, 0.01 +- 0.05 deg
  model_error: {scale: 0.1, seed: 7}       # paper: 10 % between controller model and plant
  rates: {control_hz: 100.0, plant_hz: 1000.0}
  fault_detection_delay_s: 0.0  # the paper's instant knowledge of the faults
  events:
    - {at: 6.0, inject_fault: thruster_1}
    - {at: 6.0, inject_fault: thruster_5}
