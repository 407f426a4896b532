# target_estimator: platform position/velocity.
# The shipped (flight) values. The ROS-free core and the node read the same file; the
# defaults are the published values (paper, PX4) the tuning started from.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/target_estimator:
  ros__parameters:
    rate_hz: 50.0                   # [Hz] estimate update and publishing rate; in [1, 1000]
    frame_id: map                   # frame of the target topics (REP-103 map, Z up)
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    estimator:
      method: kalman                # 'paper' (finite difference + 2nd-order low-pass, the paper's §IV) or 'kalman'; one of paper, kalman
      lost_timeout: 0.5             # [s] no accepted measurement for this long -> detected = false; 0.5 s outlasts a few dropped camera frames at 50 Hz without hiding a real loss; in (0, 10]
      cutoff_hz: 2.0                # [Hz] [paper] low-pass cutoff on the differentiated position; the paper does not print it; 2 Hz passes a ground robot's manoeuvres and cuts the differentiated camera noise; in (0, 25]
      damping: 0.7071067811865475   # [-] [paper] damping ratio of that low-pass (Butterworth: 1/sqrt(2)); in (0, 5]
      max_gap: 0.5                  # [s] [paper] a measurement gap longer than this restarts the differentiator; in (0, 10]
      # 'ca': the MPC previews the acceleration.
      # 'imm' (eleventh session), twisty_random seeds 0-90: take-off to motors off median 39.2 s
      # (46.4), relative speed p95 0.293 m/s (0.305), but touchdown error p95 6.9 cm (5.5):
      # faster, not more accurate; not shipped (README, "Eleventh session").
      model: ca                     # [kalman] 'cv' constant velocity or 'ca' constant acceleration, per axis; 'ct' coordinated turn (horizontal velocity turning at an estimated rate, for platforms that steer); 'imm' an interacting multiple model of a steady and a manoeuvring 'ca' filter; one of cv, ca, ct, imm
      # Jerk spectral density (ca): 1.0 halves the acceleration error on a 1.5 m/s circle
      # against 0.02 (0.15 vs 0.28 m/s^2).
      process_noise: 1.0            # [m^2/s^3 (cv), m^2/s^5 (ca)] [kalman] spectral density of the white acceleration (cv) or jerk (ca) driving each axis; 0.02 (cv): with 5 mm camera noise at 50 Hz the velocity error is 0.04 m/s rms on a line, a 1 m circle at 0.5 m/s and a 1 m/s^2 reversal, on par with the paper's 2 Hz filter; larger values follow manoeuvres faster and pass more noise; in (0, 100]
      # 5 mm, although the simulator's camera positions scatter 2.0 mm: with 2 mm (tenth
      # session, 752 missions of the 1001-mission batch) twisty_random's touchdowns were no
      # better (error p95 5.4 cm) and narrow_cone_far lost 2 of 68 runs to the time limit
      # (after a 0.1 s glimpse the prediction was 0.54 m off 1.5 s later; README).
      measurement_noise: 0.005      # [m] [kalman] standard deviation of one position measurement per axis; 5 mm for camera positions derived from mocap plus detection jitter; in (0, 1]
      gate: 4.0                     # [-] [kalman] reject a measurement whose Mahalanobis distance to the prediction exceeds this; 4.0 ~ the 99.9 % quantile for 3 degrees of freedom (sqrt 16.27); in [1, 100]
      gate_reset_count: 10          # [-] [kalman] after this many consecutive gated measurements the filter re-initialises on the measurement (the platform really is there; the prediction drifted, e.g. it stopped during a gap); in [1, 1000]
      initial_velocity_std: 1.0     # [m/s] [kalman] prior standard deviation of the velocity on the first measurement of a track; in (0, 10]
      initial_acceleration_std: 1.0  # [m/s^2] [kalman, ca, imm] prior standard deviation of the acceleration; in (0, 20]
      imm_process_noise: 10.0       # [m^2/s^5] [kalman, imm] jerk density of the manoeuvring filter (the steady one's is process_noise), more than process_noise; in (0, 1000]
      imm_steady_s: 1.0             # [s] [kalman, imm] mean time the platform keeps its acceleration before a manoeuvre (the steady filter's mean sojourn time; switching probability 1 - exp(-dt / this) per prediction of dt); in (0, 600]
      imm_manoeuvre_s: 0.2          # [s] [kalman, imm] mean duration of a manoeuvre (the manoeuvring filter's mean sojourn time); in (0, 600]
      turn_rate_noise: 0.5          # [rad^2/s^3] [kalman, ct] spectral density of the white noise driving the turn rate; 0.5: a ground robot that changes its turn rate by ~1 rad/s within a second is followed in a few tenths of a second; in (0, 100]
      initial_turn_rate_std: 0.5    # [rad/s] [kalman, ct] prior standard deviation of the turn rate; in (0, 10]
