# Issue 13's map, facility side: bounce_1d_hil (c = 0) over the KUKA command period (1, 4, 12
# ms) x its delay (0-3 periods; the loop delay is (D + 1) P, docs/passivity.md section 5) x the
# KUKA servo bandwidth (10, 15 (the default), 25 Hz) x the bumper's stiffness (1e3, 1e4, 1e5
# N/m) x the delay's passivity controller off / on: 3 x 4 x 3 x 3 x 2 = 216 cases.
#
# Every case runs the client port's observer (observe: true changes nothing, tested) and the
# energy rule at 0.25 J, bounce_1d_sim's approach energy (m v0^2 / 2 = 200 kg x (50 mm/s)^2 / 2):
# a loop that creates as much energy again as the orbit's contact holds (e > sqrt(2)) is
# called unstable and ends as a safety stop (rule emulation_energy) with its trace.
# The damping axis (c = 100, 400 N s/m) is the orbit-side map's (bounce_map.yaml) and was run
# on the facility at delay 0 and 15 Hz in the first round (docs/passivity.md section 6).
#
#   python scripts/bounce_map.py --workers 2 --facility     (this sweep, the orbit one, the plot)
#   facility sweep scenarios/sweeps/bounce_map_hil.yaml --workers 2
scenario: ../bounce_1d_hil.yaml
name: bounce_map_hil
description: bounce_1d_hil, KUKA period x delay x servo bandwidth x bumper stiffness x passivity off/on (facility)

set:
  client.bumper.damping_Ns_per_m: 0.0
  facility.passivity.observe: true
  facility.passivity.max_emulation_energy_J: 0.25

grid:
  facility.kuka_period_cycles: [1, 4, 12]
  facility.kuka_delay_periods: [0, 1, 2, 3]
  facility.kuka_servo.bandwidth_hz: [10.0, 15.0, 25.0]
  client.bumper.stiffness_N_per_m: [1.0e3, 1.0e4, 1.0e5]
  facility.passivity.delay: [false, true]
