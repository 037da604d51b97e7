# bounce_map_hil_corner with the energy rule on the second-order estimate of the energy in flight
# (facility.passivity.rule_in_flight: second_order; docs/passivity.md section 6d): the same 32 cases
# (KUKA period 4 / 12 ms x delay 0-3 periods x k = 1e4 / 1e5 N/m x the delay controller off / on, 15 Hz
# servo, the rule at 0.25 J), to compare which cases each estimate stops, and when.
#
#   facility sweep scenarios/sweeps/bounce_map_hil_corner_second.yaml --workers 1 --out runs/map_corner_second
scenario: ../bounce_1d_hil.yaml
name: bounce_map_hil_corner_second
description: bounce_map_hil_corner with the rule on the second-order in-flight estimate (facility)

set:
  client.bumper.damping_Ns_per_m: 0.0
  facility.passivity.observe: true
  facility.passivity.max_emulation_energy_J: 0.25
  facility.passivity.rule_in_flight: second_order

grid:
  facility.kuka_period_cycles: [4, 12]
  facility.kuka_delay_periods: [0, 1, 2, 3]
  client.bumper.stiffness_N_per_m: [1.0e4, 1.0e5]
  facility.passivity.delay: [false, true]
