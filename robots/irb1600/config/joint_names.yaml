# Arm joints of the 'irb1600' cell (ABB IRB 1600-6/1.2), in controller order.
controller_joint_names: ['joint_1', 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'joint_6']
