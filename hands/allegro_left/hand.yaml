# intermash hand manifest (see docs/adding-a-hand.md)
# A left Allegro is the mirror image of the right one: data, not code. Everything else is derived.
schema_version: 1
name: allegro_left
description: 'Allegro Hand v4 (left): mirror image of the built-in right hand across y = 0'
model: ../allegro/allegro.urdf
format: urdf
mirror: y
