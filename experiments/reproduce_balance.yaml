# Feet-in-place balance with and without model-based exoskeleton assistance (seed
# human_exoskeleton_multibody_balance, Fig. 1 C-D), on the built-in defaults (every key optional, checked
# strictly). See hexo_drake/studies/balance.py. SI units: m, s, N·s, rad.
subject: borgonovi2021
strength_factors: [1.0, 0.7, 0.4]
duration_s: 6.0
# Base profiles: the envelope scales the translation's displacement, peak velocity and acceleration together.
translation: {displacement_m: -0.12, peak_velocity_m_per_s: 0.35, peak_acceleration_m_per_s2: 3.0, onset_s: 0.5}
push: {impulse_Ns: 20.0, duration_s: 0.1, onset_s: 0.5}
postural: {feedback_delay_s: 0.12, sway_stiffness_factor: 1.5, sway_damping_factor_s: 0.4, cop_margin: 0.9}
assistance: {angle_scale_rad: 0.3, rate_scale_rad_per_s: 1.0, assisted_joints: [ankle], command_time_constant_s: 0.03}
sensors: {sample_period_s: 0.01, encoder_noise_rad: 3.5e-4, gyro_noise_rad_per_s: 0.003, gyro_bias_rad_per_s: 0.01}
fall: {foot_lift_m: 0.01, pelvis_drop_m: 0.10, settle_band_m: 0.01}
# Envelope: a 4-point scan to the maxima, then bisections to 0.5 cm / 1 N·s, one trial a task on the sweep
# runner (trials_dir: a folder to resume in; scheduler: a Dask address instead of the local workers).
envelope: {kinds: [translation_backward, push_forward], max_translation_m: 0.32, max_push_Ns: 64.0, scan_points: 4,
           resolution_m: 0.005, resolution_Ns: 1.0, trials_dir: '', scheduler: ''}
figure_strengths: [1.0, 0.7, 0.4]
seed: 0
workers: 2
