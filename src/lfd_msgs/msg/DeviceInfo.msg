# Hardware identity strings; wire-identical to industrial_msgs/DeviceInfo 0.7.3.
string model
string serial_number
string hw_version
string sw_version
string address
