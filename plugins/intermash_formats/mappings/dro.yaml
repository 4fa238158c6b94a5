# D(R,O) Grasp / GenDexGrasp robot names -> intermash hands, and which link their root pose belongs to.
# (data: edit or override with --hand; checked by tests)
format: dro
robots:
  barrett:
    hand: barrett
    base_link: bh_base_link        # after the 6 virtual root joints of model_extended.urdf
  shadowhand:
    hand: shadow
    base_link: forearm             # D(R,O)'s extended Shadow replaces world_joint (and its 90 deg yaw) by virtual joints
  allegro:
    hand: allegro_dro_left         # D(R,O)'s "allegro" is dex-urdf's LEFT hand (not a mirror image): add its URDF with
    base_link: base_link           # `intermash hand add allegro_hand_left_extended.urdf --name allegro_dro_left`
gendexgrasp:
  barrett: {hand: barrett, base_link: bh_base_link}
  allegro: {hand: allegro, base_link: base_link}    # GenDexGrasp's right Allegro = dex-urdf kinematics
  shadowhand: {hand: shadow, base_link: forearm}    # sr_grasp model: same joint names; values clamped to E3M5 limits
