# The controller of the 'gp8' cell: a Yaskawa YRC1000 (or DX200 / FS100) running MotoROS.
# Load into the cell's namespace (rosparam load ... /gp8); the control server reads these when
# started with _backend:=simple_message, sim_controller_node when started without ~protocol.
controller_protocol: motoros        # lfd_robot_control.protocols: motion port 50240, state 50241
controller_byte_order: little       # YRC1000 / DX200 / DX100; an FS100 is big-endian
