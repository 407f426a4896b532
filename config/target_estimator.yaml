# target_estimator: platform position/velocity.
# The shipped (flight) values; every field of the core's config dataclass appears, with its
# unit and origin in the comment (test_params_files.py checks completeness). The ROS-free
# core and the node read the same file; the dataclass defaults are the published values
# (paper, PX4) the tuning started from.
/**/target_estimator:   # the node under any namespace (mpc-landing run --namespace /veh1)
  ros__parameters:
    estimator:
      method: kalman   # 'paper' (finite difference + 2nd-order low-pass, the paper's §IV) or 'kalman'.
      lost_timeout: 0.5   # no accepted measurement for this long [s] -> ``detected = False``; 0.5 s outlasts a few dropped came...
      cutoff_hz: 2.0   # [paper] low-pass cutoff [Hz] on the differentiated position; the paper does not print it; 2 Hz passe...
      damping: 0.7071067811865475   # [paper] damping ratio [-] of that low-pass (Butterworth).
      max_gap: 0.5   # [paper] a measurement gap longer than this [s] restarts the differentiator.
      model: ca   # [kalman] 'ca' constant acceleration (the MPC previews the acceleration) or 'cv'.
      process_noise: 1.0   # [kalman] jerk spectral density (ca) [m^2/s^5]: 1.0 halves the acceleration error on a 1.5 m/s circle against 0.02 (0.15 vs 0.28 m/s^2).
      measurement_noise: 0.005   # [kalman] standard deviation of one position measurement per axis [m]; 5 mm for camera positions deri...
      gate: 4.0   # [kalman] reject a measurement whose Mahalanobis distance [-] to the prediction exceeds this; 4.0 ~ t...
      gate_reset_count: 10   # [kalman] after this many consecutive gated measurements the filter re-initialises on the measurement...
      initial_velocity_std: 1.0   # [kalman] prior standard deviation of the velocity [m/s] on the first measurement of a track.
      initial_acceleration_std: 1.0   # [kalman, ca] prior standard deviation [m/s^2].
