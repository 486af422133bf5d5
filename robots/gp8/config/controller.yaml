# The controller of the 'gp8' cell: a Yaskawa YRC1000 (or DX200 / FS100) running MotoROS.
# Load into the cell's namespace (rosparam load ... /gp8); the control server reads these when
# started with _backend:=simple_message, sim_controller_node when started without ~protocol.
controller_protocol: motoros        # lfd_robot_control.protocols: motion port 50240, state 50241
controller_byte_order: little       # YRC1000 / DX200 / DX100; an FS100 is big-endian
# How the controller's axis values relate to the URDF's
# (lfd_task_planner.description.joint_convention; the exporters and the control back-ends
# apply it). Identity: MotoROS takes and reports the URDF's joint values in rad (motoman_driver
# applies no coupling on the ROS side; the controller's own pulse conversion, with its
# axis-interaction corrections, happens in MotoROS).
joint_convention:
  source: "identity: MotoROS / motoman_driver apply no joint coupling on the ROS side (GP8: serial arm)"
  couplings: []
