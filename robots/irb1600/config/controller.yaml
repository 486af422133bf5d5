# The controller of the 'irb1600' cell: an ABB IRC5 running abb_driver's RAPID server
# (ROS_motionServer, ROS_stateServer, ROS_motion). Load into the cell's namespace
# (rosparam load ... /irb1600); the control server reads these when started with
# _backend:=simple_message, sim_controller_node when started without ~protocol.
controller_protocol: abb_rapid      # lfd_robot_control.protocols: motion port 11000, state 11002
controller_byte_order: little
