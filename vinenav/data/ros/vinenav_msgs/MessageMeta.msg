# What the standard ROS form of a vinenav message has no room for: the sequence number, the
# validity and the fields a camera frame (sensor_msgs/Image + CameraInfo) or an RTK fix
# (novatel_oem7_msgs/INSPVAX) cannot carry. vinenav export writes one on /vinenav/meta for each
# message it exports only as a standard type; vinenav import gives them back to the message of
# the same key and stamp, so the round trip is exact field for field.
std_msgs/Header header   # stamp and frame_id: the message's own
string key               # its vinenav key: cams/front/rgbd, gps/rtk
uint64 seq               # the publisher's sequence number
bool valid
string extra             # JSON of the other fields the standard type leaves out ({"exposure_us": 0.0, ...})
