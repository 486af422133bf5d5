# One change of the planning scene that a planned trajectory makes when it is executed:
# the gripper takes an object (ATTACH, at the end of a grasp's close) or lets it go (DETACH,
# at the end of a place's release). lfd_msgs own type (in lfd_msgs/PlannedTask).
uint8 ATTACH=1
uint8 DETACH=2
uint8 type
string object_id
# the link the object is attached to (DETACH: the one it is detached from)
string link_name
# links allowed to touch the object while it is held (the gripper's)
string[] touch_links
# index into the plan's trajectory.points: the event happens when the robot reaches it
uint32 point
# that point's time_from_start in the plan
duration time_from_start
# the object's pose in the planning frame (PlannedTask.header.frame_id) at the event, as
# planned: where it is taken from (ATTACH) or where it is set down (DETACH)
geometry_msgs/Pose object_pose
# the object's pose relative to link_name while it is held
geometry_msgs/Pose link_to_object
# the MTDF keyframe and the stage (close, release, regrasp_close, regrasp_release ...)
int32 keyframe_index
string stage
