"""Off-screen images and movies of reconstructed meshes or raw particles (PyVista/VTK).

Only this package imports PyVista, and only inside its functions, so the rest of
sphpipe (and ``import sphpipe.render``) works without a graphics stack.
"""
