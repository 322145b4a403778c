# NovAtel OEM7 extended solution status bits (novatel_oem7_msgs/BestExtendedSolutionStatus)
# Field names, types and constants as novatel_oem7_driver's released messages have them (so the
# ROS 1 MD5 and the ROS 2 type hash are the driver's); the driver's spellings are kept.
uint8 RTK_SOLUTION_VERIFIED = 1   # bit 0
uint8 PDP_SOLUTION_IS_GLIDE = 1
uint8 KLOBUCHAR_BROADCAST = 2     # bits 1-3, mask 0xE
uint8 SBAS_BROADCAST = 4
uint8 MULTI_FREQUENCY_COMPUTED = 6
uint8 PSRDIFF_CORRECTION = 8
uint8 NOVATEL_BLENDED_IONO_VALUE = 10
uint8 RTK_ASSIST_ACTIVE = 16      # bit 4
uint8 ANTENNA_INFORMATION_IS_MISSING = 32
uint8 RESERVED = 64
uint8 POSITION_INCLUDES_TERRAIN_COMPENSATION_CORRECTIONS = 128
uint8 status
