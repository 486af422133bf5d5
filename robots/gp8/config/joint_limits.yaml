# Per-joint limits in MoveIt's joint_limits.yaml convention (robot_description_planning).
# Read by lfd_task_planner.task.joint_limits; written by write_joint_limits.
# max_velocity: the URDF limits, = motoman_gp8_support/urdf/gp8_macro.xacro (ros-industrial/motoman kinetic-devel) as copied into robots/gp8/urdf/gp8_macro.xacro
# max_acceleration of joint_1_s, joint_2_l, joint_3_u, joint_4_r, joint_5_b, joint_6_t: placeholder: the support package's MoveIt config has has_acceleration_limits: false, max_acceleration: 0 (MoveIt Setup Assistant default) and the vendor publishes no joint accelerations; estimated as max_velocity / 0.5 s (full speed in 0.5 s). Replace with the controller's values (e.g. the axis acceleration parameters of the robot controller) before relying on cycle times
# jerk: not limited (has_jerk_limits: false); the planner's profiles are not jerk limited.
source:
  velocity: the URDF limits, = motoman_gp8_support/urdf/gp8_macro.xacro (ros-industrial/motoman kinetic-devel) as copied into robots/gp8/urdf/gp8_macro.xacro
  acceleration: 'placeholder: the support package''s MoveIt config has has_acceleration_limits: false, max_acceleration: 0 (MoveIt Setup Assistant default) and the vendor publishes no joint accelerations; estimated as max_velocity / 0.5 s (full speed in 0.5 s). Replace with the controller''s values (e.g. the axis acceleration parameters of the robot controller) before relying on cycle times'
  jerk: not limited
joint_limits:
  joint_1_s:
    has_velocity_limits: true
    max_velocity: 7.9412
    has_acceleration_limits: true
    max_acceleration: 15.8824
    has_jerk_limits: false
    max_jerk: 0
  joint_2_l:
    has_velocity_limits: true
    max_velocity: 6.7495
    has_acceleration_limits: true
    max_acceleration: 13.499
    has_jerk_limits: false
    max_jerk: 0
  joint_3_u:
    has_velocity_limits: true
    max_velocity: 9.0757
    has_acceleration_limits: true
    max_acceleration: 18.1514
    has_jerk_limits: false
    max_jerk: 0
  joint_4_r:
    has_velocity_limits: true
    max_velocity: 9.5993
    has_acceleration_limits: true
    max_acceleration: 19.1986
    has_jerk_limits: false
    max_jerk: 0
  joint_5_b:
    has_velocity_limits: true
    max_velocity: 9.5993
    has_acceleration_limits: true
    max_acceleration: 19.1986
    has_jerk_limits: false
    max_jerk: 0
  joint_6_t:
    has_velocity_limits: true
    max_velocity: 17.4845
    has_acceleration_limits: true
    max_acceleration: 34.969
    has_jerk_limits: false
    max_jerk: 0
