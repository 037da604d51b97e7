# Paper Sec. 4.2: feedback linearization of the free-floating dynamics (eq. 13, 15),
# rigid joints. K_p = 40, K_d = 13 on all six axes and M = I, as the paper gives them
# (they correspond to ~1 Hz, damping ratio ~1 for a unit mass, not the 10 Hz / 0.7
# its text states; we use the gains).
extends: paper_sim_jt.yaml
name: paper_sim_fl
description: Sec. 4.2 - FL controller, rigid joints, free-floating reference simulation
controller:
  type: feedback_linearization
  kp: [40, 40, 40, 40, 40, 40]
  kd: [13, 13, 13, 13, 13, 13]
  mass: [1, 1, 1, 1, 1, 1]
  null_damping_Nms_per_rad: [1, 1, 1, 1, 1, 1, 1]
