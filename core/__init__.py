"""Terrain Sketch core: the method in pure NumPy (no qgis import), one module per step.

  spacing      -- horizontal spacing of cells in metres (projected or on the WGS 84 ellipsoid)
  rating       -- rate every cell along every row and column (SPEC section 1);
                  rating_numba is the optional compiled kernel with identical results
  views        -- the four views: which profiles are drawn, front to back, left to right
  corecells    -- tolerances (as a rating or as a share of cells) and core cells (section 3)
  strokes      -- strings of core cells extended and merged into p-strokes (section 4)
  layout       -- the vertical-oblique drawing with hidden lines removed exactly (section 5)
  sketch       -- the whole pipeline for one view, as the Processing algorithm calls it
and the cartographer's toolkit around it:
  profiles     -- the DEM as profile lines in the sketch's layout (every n-th, hidden lines)
  corecell_points -- the sketch's core cells as points on the map
  guide        -- the tolerance guide: rating distributions and the share mode's tolerances
  compare      -- the three metrics sketched at matched core-cell counts (chapter 4)
"""
