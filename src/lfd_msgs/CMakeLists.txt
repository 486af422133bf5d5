cmake_minimum_required(VERSION 3.0.2)
project(lfd_msgs)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
  sensor_msgs
  shape_msgs
  trajectory_msgs
  actionlib_msgs
)

add_message_files(
  DIRECTORY msg
  FILES
  AllowedCollisionEntry.msg
  AllowedCollisionMatrix.msg
  AttachedCollisionObject.msg
  BoundingVolume.msg
  CollisionObject.msg
  Constraints.msg
  DebugLevel.msg
  DeviceInfo.msg
  DisplayTrajectory.msg
  FollowJointTrajectoryFeedback.msg
  JointConstraint.msg
  LinkPadding.msg
  LinkScale.msg
  MoveItErrorCodes.msg
  ObjectColor.msg
  ObjectType.msg
  Octomap.msg
  OctomapWithPose.msg
  OrientationConstraint.msg
  PlanningScene.msg
  PlanningSceneComponents.msg
  PlanningSceneWorld.msg
  PositionConstraint.msg
  PositionIKRequest.msg
  RobotMode.msg
  RobotState.msg
  RobotStatus.msg
  RobotTrajectory.msg
  ServiceReturnCode.msg
  TrajectorySegment.msg
  TriState.msg
  VisibilityConstraint.msg
)

add_service_files(
  DIRECTORY srv
  FILES
  ApplyPlanningScene.srv
  CmdJointTrajectory.srv
  DeleteTask.srv
  FinishRecording.srv
  GetPlanningScene.srv
  GetPositionFK.srv
  GetPositionIK.srv
  GetRobotInfo.srv
  GetTask.srv
  ListTasks.srv
  PlanStoredTask.srv
  RecordEvent.srv
  SaveTask.srv
  SceneFile.srv
  SetDrivePower.srv
  StartRecording.srv
  StopMotion.srv
  TaskPlanning.srv
)

add_action_files(
  DIRECTORY action
  FILES
  PlanTask.action
)

generate_messages(
  DEPENDENCIES
  std_msgs
  geometry_msgs
  sensor_msgs
  shape_msgs
  trajectory_msgs
  actionlib_msgs
)

catkin_package(
  CATKIN_DEPENDS
  message_runtime
  std_msgs
  geometry_msgs
  sensor_msgs
  shape_msgs
  trajectory_msgs
  actionlib_msgs
)
