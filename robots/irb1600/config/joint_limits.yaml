# Per-joint limits in MoveIt's joint_limits.yaml convention (robot_description_planning).
# Read by lfd_task_planner.task.joint_limits; written by write_joint_limits.
# max_velocity: the URDF limits, = abb_irb1600_support/urdf/irb1600_6_12_macro.xacro (ros-industrial/abb_experimental) as copied into robots/irb1600/urdf/irb1600_macro.xacro
# max_acceleration of joint_1, joint_2, joint_3, joint_4, joint_5, joint_6: placeholder: the support package's MoveIt config has has_acceleration_limits: false, max_acceleration: 0 (MoveIt Setup Assistant default) and the vendor publishes no joint accelerations; estimated as max_velocity / 0.5 s (full speed in 0.5 s). Replace with the controller's values (e.g. the axis acceleration parameters of the robot controller) before relying on cycle times
# jerk: not limited (has_jerk_limits: false); the planner's profiles are not jerk limited.
source:
  velocity: the URDF limits, = abb_irb1600_support/urdf/irb1600_6_12_macro.xacro (ros-industrial/abb_experimental) as copied into robots/irb1600/urdf/irb1600_macro.xacro
  acceleration: 'placeholder: the support package''s MoveIt config has has_acceleration_limits: false, max_acceleration: 0 (MoveIt Setup Assistant default) and the vendor publishes no joint accelerations; estimated as max_velocity / 0.5 s (full speed in 0.5 s). Replace with the controller''s values (e.g. the axis acceleration parameters of the robot controller) before relying on cycle times'
  jerk: not limited
joint_limits:
  joint_1:
    has_velocity_limits: true
    max_velocity: 2.618
    has_acceleration_limits: true
    max_acceleration: 5.236
    has_jerk_limits: false
    max_jerk: 0
  joint_2:
    has_velocity_limits: true
    max_velocity: 2.7925
    has_acceleration_limits: true
    max_acceleration: 5.585
    has_jerk_limits: false
    max_jerk: 0
  joint_3:
    has_velocity_limits: true
    max_velocity: 2.967
    has_acceleration_limits: true
    max_acceleration: 5.934
    has_jerk_limits: false
    max_jerk: 0
  joint_4:
    has_velocity_limits: true
    max_velocity: 5.585
    has_acceleration_limits: true
    max_acceleration: 11.17
    has_jerk_limits: false
    max_jerk: 0
  joint_5:
    has_velocity_limits: true
    max_velocity: 6.9813
    has_acceleration_limits: true
    max_acceleration: 13.9626
    has_jerk_limits: false
    max_jerk: 0
  joint_6:
    has_velocity_limits: true
    max_velocity: 7.854
    has_acceleration_limits: true
    max_acceleration: 15.708
    has_jerk_limits: false
    max_jerk: 0
