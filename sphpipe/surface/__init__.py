"""Surface reconstruction: the corrected centre-of-mass implicit surface and meshing."""
