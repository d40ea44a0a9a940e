"""The solids: bonds and bodies, elastic forces (explicit and implicit), zero-energy-mode
control, contact inside the implicit solve, rigid bodies."""
