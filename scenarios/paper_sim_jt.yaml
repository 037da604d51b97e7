# Paper Sec. 4.1: the generalized-Jacobian-transpose impedance controller (eq. 8, 11)
# on the free-floating servicer with rigid joints.
name: paper_sim_jt
description: Sec. 4.1 - JT controller, rigid joints, free-floating reference simulation
plant: reference
duration_s: 30.0
dt_s: 0.001

satellite:                      # paper Table 1
  mass_kg: 150.0
  inertia_kgm2: [38.0, 20.0, 23.0]

mount:                          # our choice (not in the paper): centre of the +z face
  pos_m: [0.0, 0.0, 0.59]
  quat_wxyz: [1.0, 0.0, 0.0, 0.0]

arm:
  # Elbow bent, tool pointing down-forward, away from singularities (our choice).
  q0_deg: [0.0, -40.0, 0.0, 90.0, 0.0, -40.0, 0.0]
  joints: rigid

controller:
  type: jacobian_transpose
  kp: [1000, 1000, 1000, 200, 200, 200]   # paper Sec. 4: K_P [N/m, Nm/rad]
  kd: [25, 25, 25, 4, 4, 4]               # paper Sec. 4: K_D [Ns/m, Nms/rad]
  # D_n is not in the paper: 1 Nms/rad damps the self-motion without slowing the task.
  null_damping_Nms_per_rad: [1, 1, 1, 1, 1, 1, 1]

# Fig. 2's shape (its values are not in the text; ours are a documented choice):
# hold, one rest-to-rest minimum-jerk move in x, y, z and pitch theta with
# psi = phi = 0, then a long hold to read the steady state.
trajectory:
  waypoints:
    - {t_s: 1.0}
    - {t_s: 9.0, pos_offset_m: [0.10, 0.10, -0.10], euler321_deg: [0.0, 20.0, 0.0]}

metrics:
  settle_s: 5.0     # steady window: 5 s after the move ends, to the end of the run
