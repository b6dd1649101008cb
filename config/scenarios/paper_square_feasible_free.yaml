# Energy sensitivity (issue 27, docs/report.md "Energy ordering"): the feasible square with
# the vehicle's roll and pitch free in the planner (the paper maps CMP by the
# pseudoinverse over all vehicle coordinates; the default plans keep the vehicle level).
# The period is fixed at the feasible scenario's common period (33.06 s, its
# `auto_common`) so the energies compare with it at one speed; same faults, noise and
# model error. `make demo` runs it in process (the twin: graph = twin bit for bit,
# test_harness_graph.py).
scenario:
  description: >
    The feasible square at its common period (33.06 s) with the vehicle's roll and
    pitch free in the planner (energy sensitivity), thrusters 1 and 5 fail at t = 6 s.
  model: uvms.yaml
  methods: [udmp_partial, cmp]
  path:
    preset: square
    size_m: 2.0
    period_s: 33.06             # paper_square_feasible's common period (auto_common)
    harmonics: 30
  time_scaling: none            # fixed: the level runs' speed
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
    subsystems.vehicle.coordinates: [x, y, z, roll, pitch, yaw]
