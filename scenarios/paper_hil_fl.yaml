# The FL controller of Sec. 4.2 on the facility. The paper did not run it there (its
# Sec. 4.3 showed it degrades on flexible joints); this is the run that shows why.
extends: paper_hil_jt.yaml
name: paper_hil_fl
description: FL controller on the facility (flexible joints, friction, gravity comp.)
controller:
  type: feedback_linearization
  kp: [40, 40, 40, 40, 40, 40]
  kd: [13, 13, 13, 13, 13, 13]
  mass: [1, 1, 1, 1, 1, 1]
  null_damping_Nms_per_rad: [1, 1, 1, 1, 1, 1, 1]
