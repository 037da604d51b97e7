# Issue 13's map on contact_push_hil (the probe's ~5 N push on the mockup, 9 s a case, so a
# smaller grid than bounce_map_hil's): KUKA period (1, 4, 12 ms) x delay (0, 1, 3 periods) x
# the probe contact's MuJoCo time constant (0.002 s, the default, and 0.02 s: 100x softer,
# stiffness ~ m_eff / (0.95 tc)^2, MuJoCo's solref with its default impedance 0.95) x the
# delay's passivity controller off / on (on: its default in_flight net, docs/passivity.md 2b):
# 3 x 3 x 2 x 2 = 36 cases, 15 Hz servo. The observer
# runs in every case (port_energy_J; observe: true changes nothing); no energy rule here: the
# run's own rules (F/T overload, KUKA limits, emulation error) say whether a case is unstable.
#
#   facility sweep scenarios/sweeps/contact_push_map_hil.yaml --workers 2
scenario: ../contact_push_hil.yaml
name: contact_push_map_hil
description: contact_push_hil, KUKA period x delay x contact time constant x passivity off/on (facility)

set:
  facility.passivity.observe: true

grid:
  facility.kuka_period_cycles: [1, 4, 12]
  facility.kuka_delay_periods: [0, 1, 3]
  client.contact.timeconst_s: [0.002, 0.02]
  facility.passivity.delay: [false, true]
