# vinenav's gps/dgps (schemas.GnssFix) field for field: the low-cost receiver's fix with what
# sensor_msgs/NavSatFix has no room for (GGA quality, satellites, HDOP; RMC/VTG speed and course).
# vinenav export writes it beside /gps/fix; vinenav import prefers it, so the fix round-trips exactly.
std_msgs/Header header
uint64 seq           # the publisher's sequence number (ROS 2's header has none)
float64 latitude     # deg
float64 longitude    # deg
float64 altitude     # m above mean sea level; NaN: the receiver left it empty
uint8 quality        # GGA fix quality: 0 none, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float
uint16 num_sats
float64 hdop
float64 speed        # m/s over ground; NaN: none
float64 course       # deg from north; NaN: none
float64 heading      # deg from north (HDT/THS); NaN: none
bool valid
