"""The --set overrides that pick a solver path by name in the paper-scene tests:
"implicit" is dfsph with implicit elasticity (issue 13), any other name that solver."""

IMPLICIT = ('simulation.solver="dfsph"', 'simulation.elasticity="implicit"')


def solver_overrides(name):
    """Overrides (a list) for the path ``name``: "auto", "wcsph", "dfsph" or "implicit"."""
    return list(IMPLICIT) if name == "implicit" else [f'simulation.solver="{name}"']
