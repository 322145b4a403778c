# vinenav's cmd_vel (schemas.CmdVel) field for field: geometry_msgs/Twist has no header, no
# reference to the frame the command was computed from and no validity.
# vinenav export writes it beside /cmd_vel; vinenav import prefers it, so commands round-trip exactly.
std_msgs/Header header
uint64 seq           # the publisher's sequence number (ROS 2's header has none)
float64 linear        # m/s
float64 angular       # rad/s
uint64 ref_stamp_ns   # the stamp of the newest frame the command used
bool valid
