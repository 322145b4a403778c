# vinenav planner --params FILE: the navigation parameters (any left out keep these defaults)
control:
  v_max_mps: 0.8                         # m/s
  v_min_mps: 0.15                        # m/s
  omega_max_radps: 0.8                   # rad/s
  accel_mps2: 0.5                        # m/s^2
  alpha_radps2: 1.5                      # rad/s^2
  natural_freq: 0.8                      # -; rad/s of the lateral error dynamics (kp = w^2, kd = 2 w)
  lookahead_m: 0.3                       # m
  offset_setpoint_m: 0.0                 # m
  curvature_gain: 4.0                    # -; v = v_max / (1 + gain * |curvature|)
  confidence_full: 0.6                   # -; at or above: full speed
  confidence_min: 0.2                    # -; below: creep at v_min
  max_heading_err_rad: 1.0471975511965976 # rad
supervisor:
  end_radius_m: 12.0                     # m
  centred_offset_m: 0.25                 # m
  centred_heading_deg: 8.0               # deg
  min_turn_deg: 60.0                     # deg; a turn cannot end before this
  max_turn_deg: 120.0                    # deg; past this: HELP
  slow_after_s: 1.0                      # s
  stop_after_s: 3.0                      # s
  slow_scale: 0.3                        # -
  max_back_track_m: 30.0                 # m; no turning point within this: HELP
  min_lane_spacing_m: 1.5                # m; a lane counts in TRANSIT only this far from the last one counted
  spacing_fraction: 0.7                  # -; ... and at least this share of the plan's lane spacing (no map spacing)
  spacing_tol_m: 0.4                     # m; with the map's lane spacing: a lane counts only where the map puts it, within this much of the spacing from the last one counted (odometry over a few metres is good to centimetres): looked along from the headland a vine line can pass for a lane centred
  spacing_tol_fraction: 0.15             # -
  back_speed_scale: 0.5                  # -; the lane's last metres on the back camera, slower: the turn comes
  rise_max_dist_m: 5.0                   # m; a depth rise is the turning point only from this far before the lane's surveyed end on (by the gated GPS position, along the lane; past the end always): a D435 that loses the vines' depth in the sun or at thin trunks "rises" too, and a turn 7-13 m early goes into the vine line (measured on random vineyards with D435 depth)
  heading_gain: 0.1                      # -; TRANSIT: how much each side-camera view corrects the headland heading
  home_speed_scale: 0.3                  # -; TRANSIT, the next lane counted (first seen within centred_offset_m): on at this share of the transit speed until the side camera has the lane's centre line this close to the robot's centre, then the turn in (the paper's "row at the centre of the side view"): turned in at the band's edge, the robot stood 0.2 m off the new lane's centre line, where its paths are refused. The side camera's offset of a lane beside it reads short (about half the true distance, in the simulator: the network draws the line toward the image's middle), but it crosses zero where the true one does: 0 turns in where the line is seen through the robot's centre
  home_tol_m: 0.0                        # m
  home_max_m: 0.6                        # m; ... and at most this far on from the count (a view lost on the way)
  home_map_margin_m: 0.1                 # m; ... and, with the map's lane spacing, not before this much short of where the map and odometry put the lane (one spacing from the last one counted): on random vineyards the side camera read a lane 0.3-0.6 m off as 0.0 +- 0.05 m and the turn in came 0.25-0.30 m short
  heading_min_confidence: 0.4            # -
  heading_max_offset_m: 0.3              # m
  turn_tol_deg: 2.0                      # deg; TURN_IN: done this close to the target heading
  entry_creep_m: 2.0                     # m; the end of TURN_IN (square to the lanes, centred by the side camera) and TRACK_FRONT in a lane just turned into: when the front camera's paths are refused there (entered off the centre line, they can fall below the calibrated floor, and standing still the view never changes), creep straight on the lane's heading this far for a view it accepts before asking for help
  exit_window_m: 2.0                     # m; TRACK_BACK at the lane's end with the back camera's paths refused for ``stop_after_s``: past the line's end it looks into the lane from the headland, a lane entrance's view (on reserved vineyard 900008 they fell under the floor 0.3 m past the line's end, the turning point 1.7 m on). Within ``exit_window_m`` of the surveyed end by the gated GPS (or past it; the DGPS reads up to 2 m behind), creep straight on the state's entry heading at the slow speed, the turn-side camera watching for the turning point (1.9 m past the end post at the median, 2.6 m at most, on training-side random vineyards; their headlands 5-14 m), for ``exit_creep_m`` by the odometry at most; then help
  exit_creep_m: 2.0                      # m
  support_after_s: 0.3                   # s; TRACK_FRONT: no front path this long -> the back camera helps out
  support_release_ticks: 15              # ticks; ... until the front camera has given paths this many ticks in a row
  front_support_m: 0.0                   # m; TRACK_BACK: the front camera's paths are fused too over the state's first metres while it still sees the lane (0: the back camera alone, as in the paper; see docs/control.md for what 12 m does)
turn_rate_radps: 0.5                     # rad/s
transit_speed_mps: 0.4                   # m/s
heading_gain: 1.5                        # -; transit: omega = gain * (heading to hold - yaw)
turn_gain: 2.0                           # -; TURN_IN: omega = gain * (target heading - yaw), at most turn_rate
handover_ticks: 3                        # ticks
back_omega_max_radps: 0.3                # rad/s; tracking on the back camera
min_confidence: 0.1                      # -; a found path below this is not usable (uncalibrated weights)
full_rate_interval_s: 0.135              # s; paths at least this often (7.5 Hz): full speed
slow_rate_interval_s: 0.4                # s; this seldom (2.5 Hz) or less: 30 % of the top speed
gate:
  base_m: 3.0                            # m; the receiver's error that is always allowed
  drift_per_m: 0.05                      # m; odometry error per metre travelled since the last accepted fix
  relock_after_m: 40.0                   # m; refused fixes that agree with each other this long: accepted
  fix_sigma_m: 1.0                       # m; the receiver's noise, one sigma (a DGPS / SBAS fix)
  odom_var_per_m: 0.05                   # m; m^2 of position variance added per metre travelled
  heading_gain: 0.05                     # -; per observation: how fast the odometry-to-ENU offset is learnt
heading_learn_rad: 0.05                  # rad; the front path this straight (and centred): the robot faces along the lane
rise_open_below: 0.003                   # -; the turn-side camera's near share below this is open (past the vines)
rise_structure_below: 0.004              # -; ... and its share of standing structure below this (the next line over gone too: not a gap of dead vines whose wire the depth lost)
rise_frames: 8                           # frames; open frames in a row ...
rise_open_m: 0.6                         # m; ... over at least this much travel: the turning point (a gap of dead vines whose next line the depth also lost reads open for a few tenths of a metre)
resume_s: 1.0                            # s
filter:
  q_lateral: 0.0004                      # -; m^2/s: lateral drift the odometry does not see (slip, lane bends)
  q_heading: 0.00030461741978670857      # -; rad^2/s
  r_lateral_front: 0.0009                # -; m^2 at confidence 1: measurement noise of the front camera
  r_heading_front: 0.00010966227112321507 # -
  back_scale: 6.0                        # -; a back-camera line without its points, extended to the robot: offset worse
  r_lateral_back: 0.0064                 # -; m^2: the back camera's line where it sees it (its points' centre)
  r_heading_back: 0.00030461741978670857 # -; its heading's noise, around its bias
  bias_back: 0.00030461741978670857      # -; prior of the back camera's heading bias (0: none)
  q_bias_back: 7.615435494667715e-07     # -; rad^2/s: how fast that bias may change
  gate_sigma: 4.0                        # -; a measurement this many sigmas off is not used
  back_reset_scale: 3                    # -; refused back-camera lines must agree this many times longer to reset the estimate
  confidence_power: 2.0                  # -; measurement noise grows as 1 / confidence**power
  reset_min_confidence: 0.5              # -; refused paths below this never reset the estimate
tracker_slow_scale: 0.3                  # -; the lane tracker's speed share after supervisor.slow_after_s with no path
tracker_unsure_scale: 0.5                # -; ... and with paths under the calibration's slow-down
