# The controller of the 'irb1600' cell: an ABB IRC5 running abb_driver's RAPID server
# (ROS_motionServer, ROS_stateServer, ROS_motion). Load into the cell's namespace
# (rosparam load ... /irb1600); the control server reads these when started with
# _backend:=simple_message, sim_controller_node when started without ~protocol.
controller_protocol: abb_rapid      # lfd_robot_control.protocols: motion port 11000, state 11002
controller_byte_order: little
# How the controller's axis values relate to the URDF's
# (lfd_task_planner.description.joint_convention; the exporters and the control back-ends
# apply it). Identity: the IRB 1600 is a serial arm without a J2/J3 parallel linkage, so
# abb_driver runs with J23_coupled false (corrected to false for the serial models in
# abb_experimental's robot_interface_download_irb1600_*.launch in 2025,
# ros-industrial/abb_experimental#155; older copies still say true).
joint_convention:
  source: "identity: IRB 1600 is serial, abb_driver J23_coupled false (abb_experimental#155, 2025)"
  couplings: []
