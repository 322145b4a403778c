# NovAtel OEM7 extended solution status bits (novatel_oem7_msgs/BestExtendedSolutionStatus)
uint8 status
