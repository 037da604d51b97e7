# Paper Sec. 4.3: the FL controller on flexible joints (eq. 17-18). The controller's
# model is still the rigid arm; the joints add the unmodelled dynamics.
extends: paper_sim_fl.yaml
name: paper_sim_fl_flex
description: Sec. 4.3 - FL controller, flexible joints behind the LWR torque loop
arm:
  joints: flexible
