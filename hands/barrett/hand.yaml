# intermash hand manifest (see docs/adding-a-hand.md)
schema_version: 1
name: barrett
description: 'Barrett BH8-282: kinematics of the GenDexGrasp/D(R,O) model.urdf (4 mimic relations); intermash geometry'
model: barrett.urdf
format: urdf
base_link: bh_base_link
joint_names:
- bh_j32_joint
- bh_j33_joint
- bh_j11_joint
- bh_j12_joint
- bh_j13_joint
- bh_j21_joint
- bh_j22_joint
- bh_j23_joint
mimic:
  bh_j33_joint:
    source: bh_j32_joint
    multiplier: 0.344262295082
    offset: 0.0
  bh_j13_joint:
    source: bh_j12_joint
    multiplier: 0.344262295082
    offset: 0.0
  bh_j21_joint:
    source: bh_j11_joint
    multiplier: 1.0
    offset: 0.0
  bh_j23_joint:
    source: bh_j22_joint
    multiplier: 0.344262295082
    offset: 0.0
fingers:
  thumb:
    links:
    - bh_finger_31_link
    - bh_finger_32_link
    - bh_finger_33_link
    tip_link: bh_finger_33_link
    tip_xyz: [-0.04694406, 0.02985046666666667, 0.00065625]
  index:
    links:
    - bh_finger_11_link
    - bh_finger_12_link
    - bh_finger_13_link
    tip_link: bh_finger_13_link
    tip_xyz: [-0.04694406, 0.02985046666666667, 0.00065625]
  middle:
    links:
    - bh_finger_21_link
    - bh_finger_22_link
    - bh_finger_23_link
    tip_link: bh_finger_23_link
    tip_xyz: [-0.04694406, 0.02985046666666667, 0.00065625]
keypoints:
  thumb_base:
    link: bh_finger_32_link
    xyz: [0.0, 0.0, 0.0]
  thumb_knuckle:
    link: bh_finger_32_link
    xyz: [-0.034968, 0.0015000000000000013, 0.0]
  thumb_joint:
    link: bh_finger_33_link
    xyz: [0.0, 0.0, 0.0]
  thumb_tip:
    link: bh_finger_33_link
    xyz: [-0.04694406, 0.02985046666666667, 0.00065625]
  index_base:
    link: bh_finger_11_link
    xyz: [0.0, 0.0, 0.0]
  index_knuckle:
    link: bh_finger_12_link
    xyz: [0.0, 0.0, 0.0]
  index_joint:
    link: bh_finger_13_link
    xyz: [0.0, 0.0, 0.0]
  index_tip:
    link: bh_finger_13_link
    xyz: [-0.04694406, 0.02985046666666667, 0.00065625]
  middle_base:
    link: bh_finger_21_link
    xyz: [0.0, 0.0, 0.0]
  middle_knuckle:
    link: bh_finger_22_link
    xyz: [0.0, 0.0, 0.0]
  middle_joint:
    link: bh_finger_23_link
    xyz: [0.0, 0.0, 0.0]
  middle_tip:
    link: bh_finger_23_link
    xyz: [-0.04694406, 0.02985046666666667, 0.00065625]
  wrist:
    link: bh_base_link
    xyz: [3.9222473255751894e-19, 0.04374658513286558, 0.035338370004023054]
representation_links:
- bh_base_link
- bh_finger_31_link
- bh_finger_32_link
- bh_finger_33_link
- bh_finger_11_link
- bh_finger_12_link
- bh_finger_13_link
- bh_finger_21_link
- bh_finger_22_link
- bh_finger_23_link
template_q:
  bh_j32_joint: 0.366
  bh_j33_joint: 0.126000000000012
  bh_j11_joint: 0.0
  bh_j12_joint: 0.366
  bh_j13_joint: 0.126000000000012
  bh_j21_joint: 0.0
  bh_j22_joint: 0.366
  bh_j23_joint: 0.126000000000012
palm_normal: [9.963797294377139e-18, 0.04285695001881902, 0.9990812188381305]
contact_candidates:
  bh_finger_31_link:
  - [-0.049529, 0.00191, 0.042875]
  - [-0.03653, -0.006965, 0.040317]
  - [-0.059901, -0.008583, 0.039258]
  - [-0.0378, 0.00841, 0.040916]
  - [-0.05756, 0.010732, 0.039354]
  - [-0.049169, -0.009822, 0.04137]
  - [-0.0592, 0.001482, 0.041421]
  - [-0.048522, 0.011157, 0.039928]
  - [-0.040587, 0.000114, 0.042835]
  - [-0.05441, -0.004154, 0.042875]
  bh_finger_32_link:
  - [-0.035036, 0.012014, -0.000782]
  - [-0.080027, 0.005005, 0.00293]
  - [0.008666, 0.006758, 0.003446]
  - [-0.058958, 0.009305, -0.007476]
  - [-0.012365, 0.00927, -0.007535]
  - [-0.05081, 0.005709, 0.010107]
  - [-0.020828, 0.005704, 0.01011]
  - [-0.006372, 0.009625, 0.006812]
  - [-0.066498, 0.008237, 0.008424]
  - [-0.072837, 0.007622, -0.008305]
  bh_finger_33_link:
  - [-0.013649, 0.022153, 0.000428]
  - [-0.0432, 0.036966, -0.002651]
  - [0.009086, 0.000309, 0.001868]
  - [-0.003404, 0.008966, -0.007824]
  - [-0.028523, 0.030875, 0.005729]
  - [-0.00496, 0.010371, 0.007826]
  - [-0.026005, 0.026221, -0.007678]
  - [-0.032091, 0.034942, -0.004176]
  - [-0.021449, 0.023041, 0.007673]
  - [-0.037425, 0.036156, 0.006362]
  bh_finger_11_link:
  - [-0.027509, 0.002792, 0.048733]
  - [0.011189, -0.007437, 0.04307]
  - [-0.062998, 0.006316, 0.045128]
  - [-0.005844, 0.010724, 0.045314]
  - [-0.043818, -0.010041, 0.046306]
  - [-0.012948, -0.010112, 0.046259]
  - [-0.044948, 0.010827, 0.045197]
  - [-0.059991, -0.010157, 0.044615]
  - [0.009056, 0.006713, 0.046196]
  - [-0.000804, -0.003302, 0.048733]
  bh_finger_12_link:
  - [-0.034038, 0.012123, 3.4e-05]
  - [-0.079187, 0.005904, 0.003403]
  - [0.009191, 0.007237, 3.8e-05]
  - [-0.056277, 0.006674, -0.009446]
  - [-0.01289, 0.006529, 0.009561]
  - [-0.051731, 0.005966, 0.009936]
  - [-0.01688, 0.006778, -0.009371]
  - [-0.0651, 0.01168, 0.002193]
  - [-0.071715, 0.005491, -0.00986]
  - [-0.00227, 0.006861, -0.009311]
  bh_finger_13_link:
  - [-0.01384, 0.022241, -5.4e-05]
  - [-0.042662, 0.037896, -0.000335]
  - [0.008756, 5.1e-05, 0.002932]
  - [-0.002215, 0.009516, -0.006956]
  - [-0.028758, 0.030031, 0.006529]
  - [-0.006104, 0.011805, 0.007381]
  - [-0.026714, 0.026752, -0.00768]
  - [-0.031614, 0.035501, -0.002416]
  - [-0.0117, 0.015204, -0.007828]
  - [0.002908, 0.0092, 0.002225]
  bh_finger_21_link:
  - [-0.026114, -0.000227, 0.048733]
  - [0.010229, -0.007956, 0.043916]
  - [-0.062826, 0.005682, 0.045557]
  - [-0.003825, 0.010945, 0.045064]
  - [-0.046566, -0.009264, 0.046813]
  - [-0.041866, 0.010159, 0.045951]
  - [-0.008183, -0.009192, 0.04686]
  - [-0.061275, -0.007451, 0.046373]
  - [0.006363, 0.003675, 0.048385]
  - [-0.013367, 0.003425, 0.048656]
  bh_finger_22_link:
  - [-0.034976, 0.011923, 0.001269]
  - [0.009844, 0.005559, 0.002078]
  - [-0.079315, 0.005709, 0.003435]
  - [-0.057184, 0.006934, -0.009258]
  - [-0.012535, 0.008975, -0.007777]
  - [-0.052935, 0.005669, 0.010134]
  - [-0.018925, 0.006106, 0.009843]
  - [-0.003861, 0.008427, 0.008298]
  - [-0.072116, 0.005904, -0.009549]
  - [-0.064849, 0.011648, 0.002313]
  bh_finger_23_link:
  - [-0.014714, 0.022753, -0.00133]
  - [0.008879, -0.001141, 0.00274]
  - [-0.042911, 0.037254, -0.002246]
  - [-0.002295, 0.010362, -0.006325]
  - [-0.029134, 0.029029, 0.007536]
  - [-0.007999, 0.012696, 0.007806]
  - [-0.030446, 0.030752, -0.006964]
  - [0.001414, 0.006499, 0.007082]
  - [-0.036577, 0.036409, 0.005729]
  - [-0.022686, 0.024035, -0.00749]
collision_proxies:
- link: bh_base_link
  xyz: [0.011783, 0.006314, 0.029237]
  radius: 0.032718
- link: bh_base_link
  xyz: [-0.011809, -0.006389, 0.030907]
  radius: 0.032718
- link: bh_finger_31_link
  xyz: [-0.048177, 2.9e-05, 0.030117]
  radius: 0.012779
- link: bh_finger_31_link
  xyz: [-0.048118, 5.0e-05, 0.012876]
  radius: 0.012779
- link: bh_finger_32_link
  xyz: [-0.000203, 0.001249, 0.00073]
  radius: 0.01107
- link: bh_finger_32_link
  xyz: [-0.017599, 0.001101, 0.000388]
  radius: 0.01107
- link: bh_finger_32_link
  xyz: [-0.034994, 0.000954, 4.6e-05]
  radius: 0.01107
- link: bh_finger_32_link
  xyz: [-0.052389, 0.000806, -0.000296]
  radius: 0.01107
- link: bh_finger_32_link
  xyz: [-0.069785, 0.000658, -0.000637]
  radius: 0.01107
- link: bh_finger_33_link
  xyz: [-0.007906, -0.010044, 5.5e-05]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [3.4e-05, 0.000936, -0.000103]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [-0.020679, -0.000807, 4.2e-05]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [-0.012739, 0.010173, -0.000116]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [-0.033452, 0.00843, 2.9e-05]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [-0.025512, 0.01941, -0.00013]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [-0.046226, 0.017668, 1.6e-05]
  radius: 0.009819
- link: bh_finger_33_link
  xyz: [-0.038285, 0.028648, -0.000143]
  radius: 0.009819
- link: bh_finger_11_link
  xyz: [-0.052618, -4.4e-05, 0.00714]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.052703, 2.9e-05, 0.021781]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.052789, 0.000103, 0.036421]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.035056, 1.6e-05, 0.007242]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.035142, 8.9e-05, 0.021883]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.035228, 0.000163, 0.036524]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.017495, 7.6e-05, 0.007345]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.017581, 0.000149, 0.021986]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.017666, 0.000223, 0.036626]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [6.7e-05, 0.000136, 0.007447]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-1.9e-05, 0.000209, 0.022088]
  radius: 0.012332
- link: bh_finger_11_link
  xyz: [-0.000105, 0.000283, 0.036729]
  radius: 0.012332
- link: bh_finger_12_link
  xyz: [-0.000203, 0.001249, 0.00073]
  radius: 0.01107
- link: bh_finger_12_link
  xyz: [-0.017599, 0.001101, 0.000388]
  radius: 0.01107
- link: bh_finger_12_link
  xyz: [-0.034994, 0.000954, 4.6e-05]
  radius: 0.01107
- link: bh_finger_12_link
  xyz: [-0.052389, 0.000806, -0.000296]
  radius: 0.01107
- link: bh_finger_12_link
  xyz: [-0.069785, 0.000658, -0.000637]
  radius: 0.01107
- link: bh_finger_13_link
  xyz: [-0.007906, -0.010044, 5.5e-05]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [3.4e-05, 0.000936, -0.000103]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [-0.020679, -0.000807, 4.2e-05]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [-0.012739, 0.010173, -0.000116]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [-0.033452, 0.00843, 2.9e-05]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [-0.025512, 0.01941, -0.00013]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [-0.046226, 0.017668, 1.6e-05]
  radius: 0.009819
- link: bh_finger_13_link
  xyz: [-0.038285, 0.028648, -0.000143]
  radius: 0.009819
- link: bh_finger_21_link
  xyz: [-0.052618, -4.4e-05, 0.00714]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.052703, 2.9e-05, 0.021781]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.052789, 0.000103, 0.036421]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.035056, 1.6e-05, 0.007242]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.035142, 8.9e-05, 0.021883]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.035228, 0.000163, 0.036524]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.017495, 7.6e-05, 0.007345]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.017581, 0.000149, 0.021986]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.017666, 0.000223, 0.036626]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [6.7e-05, 0.000136, 0.007447]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-1.9e-05, 0.000209, 0.022088]
  radius: 0.012332
- link: bh_finger_21_link
  xyz: [-0.000105, 0.000283, 0.036729]
  radius: 0.012332
- link: bh_finger_22_link
  xyz: [-0.000203, 0.001249, 0.00073]
  radius: 0.01107
- link: bh_finger_22_link
  xyz: [-0.017599, 0.001101, 0.000388]
  radius: 0.01107
- link: bh_finger_22_link
  xyz: [-0.034994, 0.000954, 4.6e-05]
  radius: 0.01107
- link: bh_finger_22_link
  xyz: [-0.052389, 0.000806, -0.000296]
  radius: 0.01107
- link: bh_finger_22_link
  xyz: [-0.069785, 0.000658, -0.000637]
  radius: 0.01107
- link: bh_finger_23_link
  xyz: [-0.007906, -0.010044, 5.5e-05]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [3.4e-05, 0.000936, -0.000103]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [-0.020679, -0.000807, 4.2e-05]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [-0.012739, 0.010173, -0.000116]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [-0.033452, 0.00843, 2.9e-05]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [-0.025512, 0.01941, -0.00013]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [-0.046226, 0.017668, 1.6e-05]
  radius: 0.009819
- link: bh_finger_23_link
  xyz: [-0.038285, 0.028648, -0.000143]
  radius: 0.009819
