"""The liquid and its boundary: the equation of state and its forces (WCSPH), the
walls, the incompressible solves' numerics, viscosity, surface tension and adhesion,
emitters."""
