"""MoveIt error code values (moveit_msgs/MoveItErrorCodes 0.11.4) for the ROS-free core,
so that core functions can answer in the codes the services send."""
SUCCESS = 1
FAILURE = 99999
PLANNING_FAILED = -1
INVALID_MOTION_PLAN = -2
TIMED_OUT = -6
PREEMPTED = -7
START_STATE_IN_COLLISION = -10
GOAL_IN_COLLISION = -12
INVALID_GROUP_NAME = -15
INVALID_GOAL_CONSTRAINTS = -16
INVALID_ROBOT_STATE = -17
INVALID_LINK_NAME = -18
INVALID_OBJECT_NAME = -19
FRAME_TRANSFORM_FAILURE = -21
COLLISION_CHECKING_UNAVAILABLE = -22
COMMUNICATION_FAILURE = -25
START_STATE_INVALID = -26
NO_IK_SOLUTION = -31

NAMES = {v: k for k, v in dict(globals()).items() if k.isupper() and isinstance(v, int)}


class KinematicsError(Exception):
    """A request that cannot be answered: carries the MoveIt code and a reason naming the
    field that was wrong."""

    def __init__(self, code, message):
        super().__init__(message)
        self.code = code
