# The JT controller of Sec. 4.1 on flexible joints: the robustness the paper relies on
# when it takes this controller to the facility.
extends: paper_sim_jt.yaml
name: paper_sim_jt_flex
description: JT controller, flexible joints behind the LWR torque loop
arm:
  joints: flexible
