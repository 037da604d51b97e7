# Issue 13's map, orbit side: the bounce of bounce_1d_sim over the bumper's stiffness
# (the issue's 1e3..1e5 N/m) x damping: 3 x 3 = 9 cases of the orbit truth. Each case's
# summary energy.restitution is the truth's bounce; scripts/bounce_map.py runs this sweep
# and draws it beside the delayed-bounce closed form and the sampled delayed loop
# (docs/passivity.md, docs/bounce_map.png):
#
#   facility sweep scenarios/sweeps/bounce_map.yaml --workers 2
#
# c: 0 (lossless), 100 and 400 N s/m: damping ratios c / (2 sqrt(k m)) of 0.11 / 0.035 /
# 0.011 and 0.45 / 0.14 / 0.045 on the 200 kg client; every case below critical damping.
scenario: ../bounce_1d_sim.yaml
name: bounce_map
description: bounce_1d_sim, bumper stiffness x damping (orbit truth)

grid:
  client.bumper.stiffness_N_per_m: [1.0e3, 1.0e4, 1.0e5]
  client.bumper.damping_Ns_per_m: [0.0, 100.0, 400.0]
