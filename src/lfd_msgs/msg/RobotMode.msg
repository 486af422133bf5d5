# Manual or auto mode; wire-identical to industrial_msgs/RobotMode 0.7.3.
int8 UNKNOWN=-1
int8 MANUAL=1
int8 AUTO=2
int8 val
