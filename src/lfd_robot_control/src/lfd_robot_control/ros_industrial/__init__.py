"""The generic ROS-Industrial protocol (industrial_core's simple_message): the wire format
(`message`), one TCP connection (`connection`), and the client back-ends that stream
(`streaming`) or download (`download`) trajectories."""
