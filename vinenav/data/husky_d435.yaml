# Robot description: a Clearpath Husky A200 with four Intel RealSense D435 on a mast.
# base_link: x forward, y left, z up, origin between the wheels on the ground (REP-103).
# Camera mounts: position of the optical centre in base_link, yaw (left positive) and pitch
# (down positive) of the optical axis. Intrinsics: D435 colour stream at 640x480.
name: husky_d435
length_m: 0.99
width_m: 0.67
track_m: 0.555
wheel_radius_m: 0.165
wheelbase_m: 0.512
max_speed_mps: 1.0
max_accel_mps2: 1.0
max_yaw_rate_radps: 2.0
max_yaw_accel_radps2: 3.0
cameras:
  front: {x_m: 0.10, y_m: 0.0, z_m: 1.0, yaw_deg: 0.0, pitch_deg: 12.0}
  back: {x_m: -0.10, y_m: 0.0, z_m: 1.0, yaw_deg: 180.0, pitch_deg: 12.0}
  left: {x_m: 0.0, y_m: 0.06, z_m: 1.0, yaw_deg: 90.0, pitch_deg: 12.0}
  right: {x_m: 0.0, y_m: -0.06, z_m: 1.0, yaw_deg: -90.0, pitch_deg: 12.0}
intrinsics: {width: 640, height: 480, fx: 605.4, fy: 605.6, cx: 324.6, cy: 241.3}
depth_max_m: 10.0
# The RTK GNSS-INS reports the position of this point (its output point), in base_link: the
# annotation and the RTK navigator take the lever arm off, which matters on a slope.
ins: {x_m: -0.20, y_m: 0.0, z_m: 0.75}
