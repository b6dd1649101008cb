# Beyond redundancy, unannounced (issue 23): the paper's square with thrusters 1, 5 and 2
# (a bracket and one more) lost at t = 6 s, the planner told nothing in advance
# (`fault_foresight: none`): each method runs at its own healthy feasible period (`auto`
# without faults), and the faults reach the planner only as they happen, through the
# allocator's /uvms/actuators/availability. Each method runs twice: with the onboard
# fault response (planner_node re-times the rest of the task from the plan's own state,
# docs/planner.md "Fault response") and without it (`<method>_no_response`), so the
# report puts them side by side. The response is a controlled stop: its duration is
# chosen (fault_response.stop_min_s..stop_s) so that the stop asks the least of the lost
# sway+yaw direction (docs/fault_response.md). The stop ends the plan early: no extra
# time is needed.
# Schema: docs/scenarios.md.
scenario:
  description: >
    Paper Sec. 3 square, each method at its healthy feasible period (auto, no faults
    known), thrusters 1, 5 and 2 fail unannounced (sway and yaw tied: beyond redundancy) at t = 6 s; with and without the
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
  extra_time_s: 0.0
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
    - {at: 6.0, inject_fault: thruster_2}
  planner:
    lead.in_periods: 0.15
