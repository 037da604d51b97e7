# Monte Carlo sweep: the JT controller on the emulated facility (paper Sec. 5) under
# uncertainty in the satellite mass, the KUKA transport delay and the joint friction.
#
#   facility sweep scenarios/sweeps/example_monte_carlo.yaml --workers 2
#
# Case i draws each field from numpy.random.default_rng([seed, i, crc32(field or
# group)]) and runs with scenario seed SeedSequence([seed, i]); the same file gives
# the same cases on any machine, pool or cluster.
#
# To keep the example quick, set: shortens the run to 4 s with a faster move. For the
# full 30 s paper case (about 10-15 s of compute per case), delete the set: block.
scenario: ../paper_hil_jt.yaml
name: example_monte_carlo
description: JT on the facility; mass +-10 %, KUKA delay 0-3 periods, friction x0.5-1.5

set:
  duration_s: 4.0
  trajectory.waypoints:
    - {t_s: 0.5}
    - {t_s: 2.5, pos_offset_m: [0.10, 0.10, -0.10], euler321_deg: [0.0, 20.0, 0.0]}
  metrics.settle_s: 1.0

monte_carlo:
  seed: 20240613
  samples: 8
  fields:
    satellite.mass_kg: {relative_uniform: 0.1}           # 150 kg +-10 %
    facility.kuka_delay_periods: {int_uniform: [0, 3]}   # 0-3 KUKA periods (4 ms each), both ends included
    # One friction scale per case, shared by Coulomb and viscous friction (same group).
    arm.friction.coulomb_Nm: {scale_uniform: [0.5, 1.5], group: friction}
    arm.friction.viscous_Nms_per_rad: {scale_uniform: [0.5, 1.5], group: friction}
