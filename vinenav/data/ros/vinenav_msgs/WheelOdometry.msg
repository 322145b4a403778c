# vinenav's odom (schemas.Odometry) field for field: nav_msgs/Odometry's pose and twist with each
# wheel's speed and the travel the base's MCU counts (the navigator's distance and GPS gate use it).
# vinenav export writes it beside /odom; vinenav import prefers it, so odometry round-trips exactly.
std_msgs/Header header
uint64 seq           # the publisher's sequence number (ROS 2's header has none)
float64 linear       # m/s
float64 angular      # rad/s
float64 x            # m, odom frame
float64 y            # m
float64 yaw          # rad
float64 left_wheel   # m/s
float64 right_wheel  # m/s
float64 left_travel  # m since start
float64 right_travel # m
bool valid
