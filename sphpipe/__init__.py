"""sphpipe: a unified SPH particle model for fluids and solids with phase change.

Implements B. Solenthaler, J. Schläfli, R. Pajarola, *A Unified Particle Model for
Fluid-Solid Interactions*, Computer Animation and Virtual Worlds 18 (2007).
The core library imports neither click nor PyVista.
"""

__version__ = "0.1.0"
