# NovAtel OEM7 INSPVA (the driver's novatel_oem7_msgs/INSPVA): position, velocity and attitude
# of the inertial solution. Used when a bag does not carry its own definition.
# Field names, types and constants as novatel_oem7_driver's released messages have them (so the
# ROS 1 MD5 and the ROS 2 type hash are the driver's); the driver's spellings are kept.
std_msgs/Header header
Oem7Header nov_header
float64 latitude
float64 longitude
float64 height
float64 north_velocity
float64 east_velocity
float64 up_velocity
float64 roll
float64 pitch
float64 azimuth
InertialSolutionStatus status
