"""Spellings that differ between the QGIS versions the plugin supports (3.22 to 4.x)."""
from qgis.core import Qgis

# QgsField takes QMetaType types from QGIS 3.38 on (QVariant ones are deprecated there and gone
# with Qt 6); 3.22 accepts only QVariant types.
if Qgis.QGIS_VERSION_INT >= 33800:
    from qgis.PyQt.QtCore import QMetaType

    FIELD_STRING, FIELD_INT, FIELD_DOUBLE = (QMetaType.Type.QString, QMetaType.Type.Int,
                                             QMetaType.Type.Double)
    FIELD_BOOL = QMetaType.Type.Bool
else:
    from qgis.PyQt.QtCore import QVariant

    FIELD_STRING, FIELD_INT, FIELD_DOUBLE = QVariant.String, QVariant.Int, QVariant.Double
    FIELD_BOOL = QVariant.Bool
