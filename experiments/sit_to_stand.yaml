# Sit-to-stand (issue 12): the whole-body human (borgonovi2021, gait2392 segments) in the Exo-H3-like exoskeleton
# rises from a chair with the feet in place, unassisted and with knee / knee + hip extension assistance. Every key
# optional, checked strictly. See hexo_drake/studies/sit_to_stand.py and hexo_drake/control/sit_to_stand.py (the
# plan, the chair, the assistance and the sources of every value). SI units: m, s, N, N·m; angles in degrees.
subject: borgonovi2021
anthropometry: gait2392
chair:
  height_m: 0.45
  seat_point_from_hip_m: 0.02
  seat_point_depth_m: 0.09
  stiffness_N_per_m: 100000.0
  damping_Ns_per_m: 2000.0
  friction_coefficient: 0.5
  slip_speed_m_per_s: 0.01
motion:
  duration_s: 2.0
  lean_peak_s: 1.25
  trunk_lean_deg: 38.0
  shank_tilt_deg: 24.0
  seated_cop_x_m: -0.02
  hold_s: 1.0
exo:
  hip_range_deg: [-30.0, 120.0]
  knee_flexion_range_deg: [0.0, 105.0]
  ankle_range_deg: [-20.0, 30.0]
actuators:
  torque_limit_Nm: 35.0
  speed_limit_rad_per_s: 5.0
conditions: [unassisted, knee_assist, knee_hip_assist]
knee_fraction: 0.25
hip_fraction: 0.2
gains:
  joint_stiffness_Nm_per_rad: 20000.0
  joint_damping_Nms_per_rad: 3000.0
  residual_stiffness: [0.0, 0.0, 0.0]
  residual_damping: [0.0, 0.0, 0.0]
time_step_s: 0.005
replay: true
