"""The plugin's desktop side: the sketch's outputs in a layer group and a print layout
(``results``), and the sketch designer dock (``designer``).  Modules here import QGIS; the
algorithms use only ``results``, whose work runs when QGIS loads their outputs."""
