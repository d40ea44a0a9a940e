"""Heat and phase change: diffusion and sources, the air's cooling, phase change and
its bond edits."""
