# bounce_map_hil's long-delay corner with the delay controller keeping the energy in flight in
# reserve (facility.passivity.in_flight: reserve, docs/passivity.md section 2b): KUKA period 12 ms
# x delay 0-3 periods x servo 10 / 15 / 25 Hz x k = 1e4 / 1e5 N/m, compensated: 24 cases.
# Same energy rule as bounce_map_hil (0.25 J). scripts/bounce_map.py --facility runs it too.
scenario: ../bounce_1d_hil.yaml
name: bounce_map_hil_reserve
description: bounce_1d_hil at 12 ms x delay x servo x k, compensated with the in-flight reserve (facility)

set:
  client.bumper.damping_Ns_per_m: 0.0
  facility.passivity.delay: true
  facility.passivity.in_flight: reserve
  facility.passivity.max_emulation_energy_J: 0.25

grid:
  facility.kuka_period_cycles: [12]
  facility.kuka_delay_periods: [0, 1, 2, 3]
  facility.kuka_servo.bandwidth_hz: [10.0, 15.0, 25.0]
  client.bumper.stiffness_N_per_m: [1.0e4, 1.0e5]
