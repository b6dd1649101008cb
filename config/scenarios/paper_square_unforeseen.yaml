# A fault nobody announced (issue 23): the paper's square with thrusters 1 and 5 (one
# bracket) lost at t = 6 s, but the planner is told nothing in advance
# (`fault_foresight: none`): each method runs at its own healthy feasible period (`auto`
# without faults), and the faults reach the planner only as they happen, through the
# allocator's /uvms/actuators/availability. Each method runs twice: with the onboard
# fault response (planner_node re-times the rest of the task from the plan's own state,
# docs/planner.md "Fault response") and without it (`<method>_no_response`), so the
# report puts them side by side. `extra_time_s` lets a re-timed (slower) rest finish
# (the error is scored only while the re-planned path lasts: a cut rest is unscored).
# Schema: docs/scenarios.md.
scenario:
  description: >
    Paper Sec. 3 square, each method at its healthy feasible period (auto, no faults
    known), thrusters 1 and 5 fail unannounced at t = 6 s; with and without the
    planner's onboard fault response; noise and 10 % model error.
  model: uvms.yaml
  methods: [udmp_partial, udmp_total, cmp]
  path:
    preset: square
    size_m: 2.0
    period_s: 10.0
    harmonics: 30
  time_scaling: auto
  fault_foresight: none
  fault_response: [replan, none]
  # the slowest re-timed rest (CMP at rate 0.58, fault_response.limit_scale 0.7) ends
  # 24.2 s after the first plan's end (docs/fault_response.md)
  extra_time_s: 25.0
  allocation: fault_saturation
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
