# One cell of the cell manager's library (list_robot_cells).
string name
# where its nodes run
string namespace
# the robot (the URDF's robot name) and where the cell came from
string robot
string source
# the controller protocol (controller.yaml) and the back-end: simulated, or PROTOCOL at ADDRESS
string controller_protocol
string controller
# starting | running | failed: REASON | stopped
string state
