# Log verbosity level; wire-identical to industrial_msgs/DebugLevel 0.7.3.
uint8 DEBUG=5
uint8 INFO=4
uint8 WARN=3
uint8 ERROR=2
uint8 FATAL=1
uint8 NONE=0
uint8 val
