# Span of trajectory points that belongs to one keyframe stage (lfd_msgs own type).
int32 keyframe_index
# "pick" or "place"
string keyframe_type
string object_id
# e.g. move_to_pregrasp, approach, grasp, lift, transport, place, release, retreat
string stage
# inclusive indices into trajectory.points
uint32 first_point
uint32 last_point
