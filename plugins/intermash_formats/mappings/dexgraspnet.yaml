# Joint-name mappings between DexGraspNet's MJCF Shadow and intermash hands (data, checked by tests).
format: dexgraspnet
description: DexGraspNet grasps are for its MJCF Shadow Hand (joints robot0:*, root body robot0:palm); their root
  pose is the palm's pose in the object frame.
source_joints:
- robot0:FFJ3
- robot0:FFJ2
- robot0:FFJ1
- robot0:FFJ0
- robot0:MFJ3
- robot0:MFJ2
- robot0:MFJ1
- robot0:MFJ0
- robot0:RFJ3
- robot0:RFJ2
- robot0:RFJ1
- robot0:RFJ0
- robot0:LFJ4
- robot0:LFJ3
- robot0:LFJ2
- robot0:LFJ1
- robot0:LFJ0
- robot0:THJ4
- robot0:THJ3
- robot0:THJ2
- robot0:THJ1
- robot0:THJ0
source_base: robot0:palm
targets:
  shadow:
    note: 'built-in Shadow E3M5: MJCF index k is URDF index k+1; axes checked in the palm frame (sign -1 where the
      axis is reversed); fingertips agree within 1.8 mm over 100 random poses (the little finger''s metacarpal differs
      by 1.5 mm between the models)'
    base_link: palm
    joints:
      FFJ1:
        source: robot0:FFJ0
        sign: 1.0
      FFJ2:
        source: robot0:FFJ1
        sign: 1.0
      FFJ3:
        source: robot0:FFJ2
        sign: 1.0
      FFJ4:
        source: robot0:FFJ3
        sign: -1.0
      MFJ1:
        source: robot0:MFJ0
        sign: 1.0
      MFJ2:
        source: robot0:MFJ1
        sign: 1.0
      MFJ3:
        source: robot0:MFJ2
        sign: 1.0
      MFJ4:
        source: robot0:MFJ3
        sign: -1.0
      RFJ1:
        source: robot0:RFJ0
        sign: 1.0
      RFJ2:
        source: robot0:RFJ1
        sign: 1.0
      RFJ3:
        source: robot0:RFJ2
        sign: 1.0
      RFJ4:
        source: robot0:RFJ3
        sign: 1.0
      LFJ1:
        source: robot0:LFJ0
        sign: 1.0
      LFJ2:
        source: robot0:LFJ1
        sign: 1.0
      LFJ3:
        source: robot0:LFJ2
        sign: 1.0
      LFJ4:
        source: robot0:LFJ3
        sign: 1.0
      LFJ5:
        source: robot0:LFJ4
        sign: 1.0
      THJ1:
        source: robot0:THJ0
        sign: -1.0
      THJ2:
        source: robot0:THJ1
        sign: -1.0
      THJ3:
        source: robot0:THJ2
        sign: 1.0
      THJ4:
        source: robot0:THJ3
        sign: 1.0
      THJ5:
        source: robot0:THJ4
        sign: 1.0
    fixed:
      WRJ2: 0.0
      WRJ1: 0.0
