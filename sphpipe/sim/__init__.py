"""The SPH solver: one module per physical effect, one step function calling them in order."""
