# Issue 12, orbit truth: capture of a tumbling client. The client turns at 3 deg/s about
# its minimum-inertia principal axis (client z, 35 kg m^2: a stable, torque-free spin),
# which points along inertial x, towards the servicer. The JT controller's reference is
# the tool pose relative to the client's grasp handle, carried along by the handle's
# measured pose (trajectory.relative_to; controllers/relative_trajectory.py): the tool
# first follows the handle at 10 cm, then closes in on it; the gripper closes when the
# grasp point is within 5 mm of the handle and slower than 5 mm/s relative to it; from that
# cycle the reference holds the tool's measured pose in the servicer's satellite frame
# (trajectory.hold_at_capture, on by default with a gripper: controllers/capture_hold.py,
# docs/contact.md), so the arm holds the stack's shape.
extends: paper_sim_jt.yaml
name: capture_tumbling_sim
description: JT tracks the handle of a client tumbling at 3 deg/s, the gripper closes on it, the stack is held (orbit truth)
duration_s: 14.0

arm:
  tool:
    # The 2 kg tool of hil_jt_tool_push, as a gripper (no contact probe).
    mass_kg: 2.0
    com_m: [0.01, -0.02, 0.06]
    inertia_kgm2: [0.0035, 0.0030, 0.0017]

# Client: rotated +90 deg about inertial y, so client z (its spin axis) is inertial +x
# and its -z face (the handle's) faces the servicer. The handle sits on that face, 0.15 m
# off the spin axis (it circles at 0.15 m x 3 deg/s = 7.9 mm/s): at t = 0 it is 0.10 m
# ahead (+x) of the gripper's grasp point, which at q0 is at (0.5868, 0, 0.7809) m.
# Handle in client axes (0, 0.15, -0.692) is (-0.692, 0.15, 0) inertial, so the client
# COM is at (0.6868 + 0.692, -0.15, 0.7809).
client:
  mass_kg: 200.0
  inertia_kgm2: [40.0, 45.0, 35.0]
  pos_m: [1.3788, -0.15, 0.7809]
  quat_wxyz: [0.7071067811865476, 0.0, 0.7071067811865476, 0.0]
  angvel_radps: [0.05235987755982988, 0.0, 0.0]     # 3 deg/s about inertial x = client z
  handle_pos_m: [0.0, 0.15, -0.692]
  gripper:
    target: client_handle
    grasp_point_m: [0.0, 0.0, 0.1]
    max_distance_m: 0.005
    max_speed_mps: 0.005
    after_t_s: 4.0

# Relative to the handle (offsets in handle axes = client axes): at t = 0 the grasp point
# is 0.10 m from the handle along inertial -x = handle -z; the tool follows the handle
# until 2 s, then moves 0.10 m along handle z onto it by 7 s, and stays there.
trajectory:
  relative_to: client_handle
  waypoints:
    - {t_s: 2.0}
    - {t_s: 7.0, pos_offset_m: [0.0, 0.0, 0.10]}

metrics:
  settle_s: 2.0

# Tracking a moving handle with the paper's JT gains leaves a lag (the JT law has no
# feed-forward of the reference's motion); the default 0.1 m bound holds.
