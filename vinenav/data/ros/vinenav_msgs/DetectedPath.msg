# vinenav's path/<cam> (schemas.DetectedPath) field for field: the lane path the network found in
# one camera frame, with its heatmap peaks, confidence and the side camera's depth statistics.
# vinenav export writes it beside nav_msgs/Path (the path alone, for RViz); vinenav import reads it.
std_msgs/Header header          # stamp: the path's; frame_id: base_link
uint64 seq           # the publisher's sequence number (ROS 2's header has none)
string camera                   # front, back, left, right
uint64 ref_stamp_ns             # stamp of the frame it was computed from
float64[] u_px                  # per heatmap row: column of the peak
float64[] v_px                  # per heatmap row: the row
float64[] score                 # per heatmap row: peak value 0..1
float64[] bev_x_m               # path in base_link, forward
float64[] bev_y_m               # path in base_link, left
float64 heading_rad
float64 offset_m
float64 confidence
bool found
float64 curvature_1pm
float64 near_fraction
float64 structure_fraction      # NaN: not measured
float64 p_right                 # NaN: weights without a calibration
float64 floor
float64 slow_below
bool valid
string reason                   # why there is no path to drive (none found, or refused); empty: accepted
