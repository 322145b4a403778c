# NovAtel OEM7 extended inertial solution status bits (novatel_oem7_msgs/INSExtendedSolutionStatus)
uint32 status
