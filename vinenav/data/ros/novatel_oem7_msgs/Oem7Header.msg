# NovAtel OEM7 log header (novatel_oem7_msgs/Oem7Header)
# Field names, types and constants as novatel_oem7_driver's released messages have them (so the
# ROS 1 MD5 and the ROS 2 type hash are the driver's); the driver's spellings are kept.
uint16 OEM7MSGTYPE_LOG = 0
string message_name
uint16 message_id
uint8 message_type
uint32 sequence_number
uint8 time_status
uint16 gps_week_number
uint32 gps_week_milliseconds
