# Service success or failure; wire-identical to industrial_msgs/ServiceReturnCode 0.7.3.
int8 SUCCESS=1
int8 FAILURE=-1
int8 val
