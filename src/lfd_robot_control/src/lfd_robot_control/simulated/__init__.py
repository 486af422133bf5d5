"""The strict simulated controllers, one module per protocol on one base (`base.SimServer`):
`ros_industrial`, `abb_rapid`, `motoros` (with `motoros_motion`, `motoros_io`), `kuka_rsi`.

`SimulatedBackend` (the in-process simulated robot, `lfd_robot_control.simulated_robot`) is
re-exported here for the import path it had before the controllers moved in.
"""
from ..simulated_robot import SimulatedBackend  # noqa: F401
