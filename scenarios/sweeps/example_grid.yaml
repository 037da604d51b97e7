# Grid sweep: the JT controller of paper Sec. 4.1 (rigid joints, reference simulation)
# over three stiffness levels and three satellite masses: 3 x 3 = 9 cases.
#
#   facility sweep scenarios/sweeps/example_grid.yaml --workers 2
#
# To keep the example quick, set: shortens the run to 4 s with a faster move (2 s
# instead of the paper's 8 s). For the full 30 s paper case, delete the set: block;
# each case then runs the base scenario's own duration and trajectory.
scenario: ../paper_sim_jt.yaml
name: example_grid
description: JT stiffness x satellite mass, reference simulation, shortened move

set:
  duration_s: 4.0
  trajectory.waypoints:
    - {t_s: 0.5}
    - {t_s: 2.5, pos_offset_m: [0.10, 0.10, -0.10], euler321_deg: [0.0, 20.0, 0.0]}
  metrics.settle_s: 1.0

grid:
  controller.kp:                        # K_P diagonal [N/m] x3, [Nm/rad] x3
    - [500, 500, 500, 100, 100, 100]
    - [1000, 1000, 1000, 200, 200, 200]  # the paper's gains
    - [2000, 2000, 2000, 400, 400, 400]
  satellite.mass_kg: [100.0, 150.0, 200.0]
