# Sweep throughput of a contact scenario (issue 15's acceptance: cases per minute before and
# after the compiled cycle): contact_push_sim's probe push over two client masses and three
# JT stiffness levels, 2 x 3 = 6 cases of 4.5 s each (through the first contact at ~2.7 s
# and the push; the full 9 s run adds the withdrawal only).
#
#   facility sweep benchmarks/sweeps/contact_push_grid.yaml --workers 1 --out runs/cp_grid
scenario: ../../scenarios/contact_push_sim.yaml
name: contact_push_grid
description: contact_push_sim, client mass x JT stiffness, 4.5 s (a throughput benchmark)

set:
  duration_s: 4.5

grid:
  client.mass_kg: [100.0, 200.0]
  controller.kp:                        # K_P diagonal [N/m] x3, [Nm/rad] x3
    - [500, 500, 500, 100, 100, 100]
    - [1000, 1000, 1000, 200, 200, 200]  # the paper's gains
    - [2000, 2000, 2000, 400, 400, 400]
