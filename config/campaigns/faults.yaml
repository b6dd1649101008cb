# The fault campaign of issue 14: `make campaign` (or `uvms campaign faults`).
# Schema and results: docs/robustness.md. Cells = fault cases x methods x seeds; each cell
# is one in-process run of the base scenario with the case's events instead of the base's.
campaign:
  description: >
    Every single thruster failing at three times, every bracket pair (k, k+4), partial
    efficiency 25/50/75 % of one horizontal and one vertical thruster, detection delays
    0 / 0.2 / 1 s of the bracket-1 failure; UDMP Case I and CMP; three noise seeds.
  # The base: the feasible paper square (noise, 10 % model error). Its period is computed
  # once, as the base scenario plans it (common_period: true), and every cell runs at it.
  scenario: paper_square_feasible
  common_period: true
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
