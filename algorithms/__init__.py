"""Processing algorithms of the Terrain Sketch provider, one per module."""
