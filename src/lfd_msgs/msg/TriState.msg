# Three-valued flag; wire-identical to industrial_msgs/TriState 0.7.3.
int8 UNKNOWN=-1
int8 TRUE=1
int8 ON=1
int8 ENABLED=1
int8 HIGH=1
int8 CLOSED=1
int8 FALSE=0
int8 OFF=0
int8 DISABLED=0
int8 LOW=0
int8 OPEN=0
int8 val
