#!/usr/bin/python3
"""Draw a ratings raster (output of terrainsketch:ratecells) as a PNG, for a quick look.

Usage: /usr/bin/python3 scripts/preview_ratings.py RATINGS.tif OUTPUT.png

Two panels, row rating and column rating, each showing the cells of largest rating as a
terrain sketch would pick them: black the 2.5 % of cells with the largest positive rating
(crests, silhouettes), grey the 1 % with the most negative (valleys).  Not part of the plugin.
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from osgeo import gdal  # noqa: E402


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__.split("\n\n")[1])
    ds = gdal.Open(argv[1])
    if ds is None or ds.RasterCount != 2:
        sys.exit(f"{argv[1]} is not a two-band ratings raster")
    bands = [ds.GetRasterBand(i) for i in (1, 2)]
    fig, axes = plt.subplots(1, 2, figsize=(12, 6.4), constrained_layout=True)
    colours = ListedColormap(["#ffffff", "#9a9a9a", "#000000"])
    for ax, band in zip(axes, bands):
        r = band.ReadAsArray()
        valid = np.isfinite(r)
        convex = np.nanpercentile(np.where(valid, r, np.nan), 97.5)
        concave = np.nanpercentile(np.where(valid, r, np.nan), 1.0)
        picture = np.zeros(r.shape)
        picture[valid & (r < min(concave, 0))] = 1
        picture[valid & (r > max(convex, 0))] = 2
        picture[~valid] = np.nan
        ax.imshow(picture, cmap=colours, vmin=0, vmax=2, interpolation="nearest")
        ax.set_title(f"{band.GetDescription()}\n"
                     f"black > {convex:.4g}, grey < {concave:.4g} {band.GetUnitType()}")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.savefig(argv[2], dpi=90)
    print(f"wrote {argv[2]}")


if __name__ == "__main__":
    main(sys.argv)
