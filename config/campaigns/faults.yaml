# The fault campaign of issue 14: `make campaign` (or `uvms campaign faults`).
# Schema and results: docs/robustness.md. Cells = fault cases x methods x seeds; each cell
# is one in-process run of the base scenario with the case's events instead of the base's.
campaign:
  description: >
    Every single thruster failing at three times, every bracket pair (k, k+4), partial
    efficiency 25/50/75 % of one horizontal and one vertical thruster, detection delays
    0 / 0.2 / 1 s of the bracket-1 failure, and every set of three thrusters whose loss
    loses a wrench direction (beyond redundancy, one seed); UDMP Case I and CMP; three
    noise seeds. Unforeseen: the planner is told nothing in advance (each method at the
    healthy common period) and answers each fault on board (fault_response: replan).
  # The base: the feasible paper square (noise, 10 % model error). Its period is computed
  # once, as the base scenario plans it (common_period: true), and every cell runs at it.
  scenario: paper_square_feasible
  common_period: true
  # issue 23: faults unforeseen (the period is planned healthy; the planner learns of a
  # fault from the allocator as it happens) and answered on board by a re-plan; the cells
  # run extra_time_s past the first plan's end so that a re-timed rest can finish.
  fault_foresight: none
  fault_response: replan
  extra_time_s: 12.0
  # plan_lp_bound: false (default): the planner's LP bound, 90 % of a plan's time, is not
  # computed for the cells (no cell number reads it; docs/robustness.md).
  methods: [udmp_partial, cmp]
  seeds: [1, 2, 3]
  # Recovery: time after the first fault until the end-effector error stays within this
  # band for 1 s (m).
  recovery_band_m: 0.05
  cell_timeout_s: 900
  faults:
    # `at`: fractions of the run (0..1), rounded to the control grid.
    - {class: single, actuators: thrusters, at: [0.25, 0.5, 0.75]}
    - {class: bracket, pairs: 'k,k+4', at: [0.5]}
    - {class: partial, actuators: [thruster_2, thruster_6], efficiencies: [0.25, 0.5, 0.75],
       at: [0.5]}
    - {class: detection_delay, actuators: [thruster_1, thruster_5], delays_s: [0.0, 0.2, 1.0],
       at: [0.5]}
    # every set of `size` thrusters whose loss loses a vehicle wrench direction (the rank of
    # the working thrusters' columns below 6: with this model all 56 sets of three)
    - {class: beyond_redundancy, size: 3, at: [0.5], seeds: [1]}
