# Sweep throughput of the facility plant (issue 15): paper_hil_jt (flexible joints, Stribeck
# friction, gravity compensation, the KUKA at 4 ms), 3 satellite masses x 2 command delays = 6
# cases of 3 s with a faster move, as scenarios/sweeps/example_grid.yaml does for the reference plant.
#
#   facility sweep benchmarks/sweep_facility_grid.yaml --workers 1 --out /tmp/sweep_facility
#
# Every case of it takes the compiled cycle (its summary's cycle block says so); the figures
# before and after are in docs/architecture.md, The compiled cycle.
scenario: ../scenarios/paper_hil_jt.yaml
name: sweep_facility_grid
description: facility sweep throughput, paper_hil_jt shortened, mass x KUKA command delay

set:
  duration_s: 3.0
  trajectory.waypoints:
    - {t_s: 0.5}
    - {t_s: 2.5, pos_offset_m: [0.10, 0.10, -0.10], euler321_deg: [0.0, 20.0, 0.0]}
  metrics.settle_s: 0.5

grid:
  satellite.mass_kg: [100.0, 150.0, 200.0]
  facility.kuka_delay_periods: [0, 1]
