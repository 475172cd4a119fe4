"""Terrain Sketch core: the method in pure NumPy (no qgis import).

Pipeline, one module per step:
  rating     -- rate every cell along every row and column (SPEC section 1)
  (later)    -- core cells, p-strokes, the vertical-oblique layout
"""
