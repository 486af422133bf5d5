# Arm joints of the 'gp8' cell (Motoman GP8), in controller order.
controller_joint_names: ['joint_1_s', 'joint_2_l', 'joint_3_u', 'joint_4_r', 'joint_5_b', 'joint_6_t']
