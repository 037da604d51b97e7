# Issue 13's map, facility side: bounce_1d_hil over the bumper's stiffness x damping (as
# bounce_map.yaml) x the KUKA command period (1, 4, 12 ms; the loop delay (D + 1) P) x the
# delay's passivity controller off / on: 3 x 3 x 3 x 2 = 54 cases. scripts/bounce_map.py
# --facility runs it and draws its points beside the closed form (docs/bounce_map.png):
#
#   facility sweep scenarios/sweeps/bounce_map_hil.yaml --workers 2
scenario: ../bounce_1d_hil.yaml
name: bounce_map_hil
description: bounce_1d_hil, bumper stiffness x damping x KUKA period x passivity off/on (facility)

grid:
  client.bumper.stiffness_N_per_m: [1.0e3, 1.0e4, 1.0e5]
  client.bumper.damping_Ns_per_m: [0.0, 100.0, 400.0]
  facility.kuka_period_cycles: [1, 4, 12]
  facility.passivity.delay: [false, true]
