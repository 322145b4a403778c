# NovAtel OEM7 position or velocity type (novatel_oem7_msgs/PositionOrVelocityType)
uint32 NONE = 0
uint32 FIXEDPOS = 1
uint32 FIXEDHEIGHT = 2
uint32 DOPPLER_VELOCITY = 8
uint32 SINGLE = 16
uint32 PSRDIFF = 17
uint32 WAAS = 18
uint32 PROPAGATED = 19
uint32 L1_FLOAT = 32
uint32 NARROW_FLOAT = 34
uint32 L1_INT = 48
uint32 WIDE_INT = 49
uint32 NARROW_INT = 50
uint32 RTK_DIRECT_INS = 51
uint32 INS_SBAS = 52
uint32 INS_PSRSP = 53
uint32 INS_PSRDIFF = 54
uint32 INS_RTKFLOAT = 55
uint32 INS_RTKFIXED = 56
uint32 type
