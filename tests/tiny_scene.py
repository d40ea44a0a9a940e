"""A tiny valid scene (a 0.15 m water box in a 0.3 m tank at 5 cm spacing) that the
scene-file tests vary one key at a time."""

TINY = """\
name = "tiny"

[simulation]
duration = 0.01
fps = 100
particle_spacing = 0.05

[container]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.3, 0.3]

[materials.water]
rest_density = 1000.0
gas_constant = 100.0

[[objects]]
name = "column"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.15, 0.15, 0.15]
"""
