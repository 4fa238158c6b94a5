"""Public grasp dataset formats (DexGraspNet, D(R,O), MultiDex, CMap, GRAB): import, export, joint mappings."""
