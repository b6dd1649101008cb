# The beyond-redundancy class of `faults.yaml` alone (issue 23): every set of three
# thrusters whose loss loses a vehicle wrench direction (56 sets with this model), one
# seed, UDMP Case I and CMP, unforeseen and answered on board. The same cells as that
# class of `make campaign` (same base, period, settings), for a quicker look at the tilt
# and the end effector beyond redundancy: `uvms campaign faults_beyond_redundancy`.
# Schema and results: docs/robustness.md.
campaign:
  description: >
    Every set of three thrusters whose loss loses a wrench direction (beyond redundancy),
    one seed; UDMP Case I and CMP. Unforeseen: the planner is told nothing in advance
    (each method at the healthy common period) and answers each fault on board
    (fault_response: replan). The beyond-redundancy class of faults.yaml alone.
  scenario: paper_square_feasible
  common_period: true
  fault_foresight: none
  fault_response: replan
  extra_time_s: 12.0
  methods: [udmp_partial, cmp]
  seeds: [1, 2, 3]
  recovery_band_m: 0.05
  cell_timeout_s: 900
  faults:
    - {class: beyond_redundancy, size: 3, at: [0.5], seeds: [1]}
