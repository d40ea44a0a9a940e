"""The --set overrides that pick a solver path by name in the paper-scene tests:
"implicit" and "corotated" are dfsph with that elasticity (issues 13 and 30), "explicit"
is wcsph with explicit elasticity (the default before issue 30), any other name that
solver ("auto": the shipped defaults)."""

PATHS = {
    "implicit": ('simulation.solver="dfsph"', 'simulation.elasticity="implicit"'),
    "corotated": ('simulation.solver="dfsph"', 'simulation.elasticity="corotated"'),
    "explicit": ('simulation.solver="wcsph"',),
}


def solver_overrides(name):
    """Overrides (a list) for the path ``name``."""
    return list(PATHS.get(name, (f'simulation.solver="{name}"',)))
