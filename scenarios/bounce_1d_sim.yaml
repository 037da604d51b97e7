# Issue 13, orbit truth: a bounce that can be solved on paper. The client (a free 200 kg
# body) drifts along inertial -x into a bumper fixed in inertial space, 1.4 m from the
# servicer, which holds its pose and takes no part. The bumper is a linear unilateral
# spring-damper (facility/client/bumper.py); summary.json's energy.restitution is the
# exit over entry normal speed (c = 0: 1 in orbit; with c: the closed form of
# facility/passivity/analysis.py, docs/passivity.md).
#
#   facility run scenarios/bounce_1d_sim.yaml --out runs/bounce
extends: paper_sim_jt.yaml
name: bounce_1d_sim
description: a 200 kg client bounces off a fixed linear bumper at 50 mm/s (orbit truth, issue 13)
# 0.2 s to close the 10 mm gap, then the contact: half a period pi sqrt(m / k) = 0.44 s at
# k = 1e4 N/m (1.40 s at the map's softest, 1e3 N/m); 2 s covers both with time to leave.
duration_s: 2.0

client:
  # m: issue 12's client (a small-satellite bus of the ESPA-plus class, docs/contact.md).
  mass_kg: 200.0
  inertia_kgm2: [40.0, 45.0, 35.0]
  # 2 m ahead of the servicer along x: its face 0.86 m clear of the holding tool (no contact
  # pair without a probe anyway), and where bounce_1d_hil's client KUKA can render it.
  pos_m: [2.0, 0.0, 0.78]
  # v0: 50 mm/s, the order of a docking or berthing contact speed (the lead's air-bearing
  # docking case approached at 20 mm/s; contact_hil_notes.md); slow enough for the KUKA.
  linvel_mps: [-0.05, 0.0, 0.0]
  bumper:
    # k: 1e4 N/m, the middle of the issue's map (1e3..1e5 N/m): a compliant docking
    # bumper that takes the 0.25 J of the approach in 7 mm (v0 sqrt(m / k)), peak force
    # v0 sqrt(k m) = 71 N, well inside a facility F/T sensor's range.
    stiffness_N_per_m: 1.0e4
    # c: 0, a lossless bumper: every joule the emulation adds shows as e > 1 (the issue's
    # c = 0 acceptance case). The map varies it.
    damping_Ns_per_m: 0.0
    # The face 10 mm in front of the plate's outer face (client x = -0.558 m), normal +x.
    face_point_m: [1.432, 0.0, 0.78]
    normal: [1.0, 0.0, 0.0]
    contact_point_m: [-0.558, 0.0, 0.0]

# The servicer holds its start pose.
trajectory:
  waypoints:
    - {t_s: 0.5}

metrics:
  settle_s: 0.5
