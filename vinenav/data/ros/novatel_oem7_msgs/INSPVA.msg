# NovAtel OEM7 INSPVA (the driver's novatel_oem7_msgs/INSPVA): position, velocity and attitude
# of the inertial solution. Used when a bag does not carry its own definition.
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
