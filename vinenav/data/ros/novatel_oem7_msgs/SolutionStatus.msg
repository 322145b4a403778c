# NovAtel OEM7 solution status (novatel_oem7_msgs/SolutionStatus)
uint32 SOL_COMPUTED = 0
uint32 INSUFFICIENT_OBS = 1
uint32 status
