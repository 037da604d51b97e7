# Issue 13, facility side: bounce_1d_sim on the emulated facility. The client mockup rides
# on the second KUKA (facility.client_robot) through its flange F/T sensor; the bumper is
# fixed in the lab where T_lab_inertial puts bounce_1d_sim's inertial bumper (it stands still:
# T_lab_inertial is fixed), and acts on the mockup; the flange sensor's wrench drives the
# virtual client, which the client KUKA renders ((D + 1) P cycles late, docs/passivity.md).
# summary.json energy: the virtual client's restitution, the emulation two-port's energy,
# the identified loop delay. Compare with the orbit truth:
#
#   facility run scenarios/bounce_1d_sim.yaml --out runs/bounce_sim
#   facility run scenarios/bounce_1d_hil.yaml --out runs/bounce_hil
extends: bounce_1d_sim.yaml
name: bounce_1d_hil
description: bounce_1d_sim on the facility - the mockup on the client KUKA bounces off a bumper fixed in the lab
plant: facility

arm:
  # The facility's client needs the wrist F/T sensor (it measures the servicer's contact for
  # the virtual base); contact_push_sim's 2 kg tool, without a probe: the servicer touches nothing.
  tool:
    mass_kg: 2.0
    com_m: [0.01, -0.02, 0.06]
    inertia_kgm2: [0.0035, 0.0030, 0.0017]

facility:
  kuka_period_cycles: 4        # KUKA RSI: 4 ms, both robots
  kuka_delay_periods: 0
  kuka_interpolate: true
  base_integrator: momentum
  gravity_compensation: true
  feasibility_check: true
  wrench_feedback: true
  client_robot:
    # bounce_1d_sim's client sits 0.8 m further along inertial x (the lab's +y) than the
    # default client the default base was placed for (docs/contact.md): the base moves with it.
    base_pos_m: [1.95, 4.21, 0.0]
