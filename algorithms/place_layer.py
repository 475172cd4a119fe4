"""terrainsketch:placelayer -- any vector layer drawn into a sketch (SPEC sections 8 and 9).

Summits, towns, rivers, trails, contours: placed with the sketch's own projection and hidden
by the sketch's own hidden-line rule, from any side, any azimuth, geographic DEMs.  The layout
given as SKETCH carries its view record (view_record_store); the DEM it names (or the one given
as DEM) is read again and checked against the record, the view grid recomputed
(core.placement.ObliqueFrame), and the features placed by core.placement.

Panorama layouts (SPEC section 10) are placed through ``core.panorama.placement_frame(record,
dem, valid)``, a frame with the same members as ObliqueFrame; until core.panorama provides it a
panorama layout is refused with a message that says so.
"""
import math

import numpy as np
from qgis.core import (
    QgsCoordinateReferenceSystem,
    QgsCoordinateTransform,
    QgsCsException,
    QgsFeature,
    QgsFeatureRequest,
    QgsFeatureSink,
    QgsField,
    QgsFields,
    QgsProcessing,
    QgsProcessingException,
    QgsProcessingMultiStepFeedback,
    QgsProcessingParameterEnum,
    QgsProcessingParameterFeatureSink,
    QgsProcessingParameterFeatureSource,
    QgsProcessingParameterField,
    QgsProcessingParameterNumber,
    QgsProcessingParameterRasterLayer,
    QgsProcessingParameterVectorLayer,
    QgsRasterLayer,
    QgsWkbTypes,
)

from ..core import placement, view_record
from . import common_parameters as common
from . import dem_reading, geometry_arrays, input_guard, placement_styles, view_record_store
from .base import TerrainSketchAlgorithm
from .compat import FIELD_BOOL
from .gdal_access import no_new_sidecars, source_path

ELEVATION_LABELS = ("The DEM's surface", "The feature's own z", "The DEM's plus HEIGHT_OFFSET")
HIDDEN_LABELS = ("Drop them", "Keep them with visible = false")


def panorama_frame(record, dem, valid):
    """The placement frame of a panorama layout, from core.panorama (SPEC section 10's
    mapping).  None when this version has no panorama placement."""
    try:
        from ..core import panorama
    except ImportError:
        return None
    make = getattr(panorama, "placement_frame", None)
    return None if make is None else make(record, dem, valid)


def place_points(frame, *args, **kwargs):
    """core.placement.place_points, or the frame's own (a panorama places on the ground)."""
    own = getattr(frame, "place_points", None)
    return own(*args, **kwargs) if callable(own) else placement.place_points(frame, *args,
                                                                             **kwargs)


def place_lines(frame, *args, **kwargs):
    own = getattr(frame, "place_lines", None)
    return own(*args, **kwargs) if callable(own) else placement.place_lines(frame, *args,
                                                                            **kwargs)


def frame_for(record, dem, valid):
    """The placement frame of a record: oblique or panorama (None: not available)."""
    if record["kind"] == view_record.PANORAMA:
        return panorama_frame(record, dem, valid)
    return placement.ObliqueFrame.from_record(record, dem, valid)


class PlaceLayer(TerrainSketchAlgorithm):
    SKETCH = "SKETCH"
    INPUT = "INPUT"
    DEM = "DEM"
    ELEVATION = "ELEVATION"
    HEIGHT_OFFSET = "HEIGHT_OFFSET"
    HIDDEN = "HIDDEN"
    LABEL_FIELD = "LABEL_FIELD"
    OUTPUT = "OUTPUT"
    RASTER_KINDS = {"DEM": "DEM (the one the sketch was drawn from)"}

    def __init__(self):
        super().__init__()
        self._style = None

    def name(self):
        return "placelayer"

    def displayName(self):  # noqa: N802
        return self.tr("Place layer into sketch")

    def tags(self):
        return self.tr("sketch,place,layer,labels,summits,towns,rivers,trails,contours,"
                       "hidden lines,oblique,plan-oblique,drape").split(",")

    def shortHelpString(self):  # noqa: N802
        return self.tr(
            "<p>Draws one of your map layers (summits, towns, rivers, trails, contours, "
            "boundaries) into a terrain sketch: each feature is placed on the terrain with the "
            "sketch's own projection, and what the terrain in front of it hides is cut away "
            "exactly as the sketch's own lines are cut, from any side, any azimuth, for "
            "projected and geographic DEMs.</p>"
            "<h3>Parameters</h3>"
            "<p><b>Sketch layout</b>: the <i>Sketch layout</i> output of <i>Sketch terrain</i>. "
            "It records its view (a GeoPackage metadata item, a NAME.tsview.json file beside a "
            "shapefile, or a property of a temporary layer); a layer without that record is "
            "refused.</p>"
            "<p><b>Layer to place</b>: points, lines or polygons (placed as their outlines), "
            "single or multi, with or without z, in any CRS (transformed to the DEM's). "
            "Features off the DEM or over nodata are dropped (lines are cut there) and counted "
            "in the log; attributes are kept.</p>"
            "<p><b>DEM</b> (optional): the DEM the sketch was drawn from, if it has moved since; "
            "it must match the record (grid and elevations).</p>"
            "<p><b>Elevation</b>: the DEM's surface (bilinear between cell centres), the "
            "feature's own z (a GPS track, a flight line), or the DEM's plus <b>Height "
            "offset</b> in metres (a label anchor above a summit).</p>"
            "<p><b>Hidden parts</b>: dropped, or kept with <i>visible</i> false (drawn dashed: "
            "a trail behind a ridge).</p>"
            "<p><b>Label field</b> (optional, points): labels above the visible points, none "
            "for hidden ones.</p>"
            "<p><b>Placed layer</b>: the input's fields plus <i>visible</i>, in the layout's "
            "coordinates; draw it above the sketch (<i>Export sketch for print</i>: Layers "
            "drawn above).</p>")

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(common.with_help(QgsProcessingParameterVectorLayer(
            self.SKETCH, self.tr("Sketch layout (OUTPUT_LAYOUT of Sketch terrain)"),
            [QgsProcessing.SourceType.TypeVectorLine]),
            self.tr("The layout the layer is placed into; it records its view.")))
        self.addParameter(common.with_help(QgsProcessingParameterFeatureSource(
            self.INPUT, self.tr("Layer to place"),
            [QgsProcessing.SourceType.TypeVectorAnyGeometry]),
            self.tr("Points, lines or polygons, in any CRS.")))
        self.addParameter(common.advanced(common.with_help(QgsProcessingParameterRasterLayer(
            self.DEM, self.tr("DEM (if moved since sketching)"),
            optional=True),
            self.tr("Empty: the DEM the layout records."))))
        self.addParameter(common.with_help(QgsProcessingParameterEnum(
            self.ELEVATION, self.tr("Elevation"),
            options=[self.tr(label) for label in ELEVATION_LABELS], defaultValue=0),
            self.tr("Where the features lie in height.")))
        self.addParameter(common.with_decimals(common.with_help(QgsProcessingParameterNumber(
            self.HEIGHT_OFFSET, self.tr("Height offset (metres; Elevation 2)"),
            type=QgsProcessingParameterNumber.Type.Double, defaultValue=0.0),
            self.tr("Added to the DEM's elevation with Elevation 2.")), 1))
        self.addParameter(common.with_help(QgsProcessingParameterEnum(
            self.HIDDEN, self.tr("Hidden parts"),
            options=[self.tr(label) for label in HIDDEN_LABELS], defaultValue=0),
            self.tr("Drop what the terrain hides, or keep it with visible = false.")))
        self.addParameter(common.with_help(QgsProcessingParameterField(
            self.LABEL_FIELD, self.tr("Label field (points)"), parentLayerParameterName=self.INPUT,
            optional=True),
            self.tr("Points get labels of this field above them; hidden points none.")))
        self.addParameter(common.with_help(QgsProcessingParameterFeatureSink(
            self.OUTPUT, self.tr("Placed layer")),
            self.tr("The placed features in the layout's coordinates: the input's fields plus "
                    "visible; draw it above the sketch.")))

    # ------------------------------------------------------------------ processing

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        steps = QgsProcessingMultiStepFeedback(4, feedback)
        self._parent_feedback = feedback  # a cancel before the run is seen there only
        sketch_layer = self.parameterAsVectorLayer(parameters, self.SKETCH, context)
        if sketch_layer is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.SKETCH))
        record = view_record_store.load(sketch_layer, self.SKETCH)
        source = self.parameterAsSource(parameters, self.INPUT, context)
        if source is None:
            raise QgsProcessingException(self.invalidSourceError(parameters, self.INPUT))
        mode = self.parameterAsEnum(parameters, self.ELEVATION, context)
        offset = self.parameterAsDouble(parameters, self.HEIGHT_OFFSET, context)
        keep_hidden = self.parameterAsEnum(parameters, self.HIDDEN, context) == 1
        label_field = self.parameterAsString(parameters, self.LABEL_FIELD, context) or None
        if not math.isfinite(offset):
            raise QgsProcessingException(self.tr(
                "HEIGHT_OFFSET must be a finite number of metres, not {0}.").format(offset))
        kind = self._kind(source)
        if mode == placement.OWN_Z and not QgsWkbTypes.hasZ(source.wkbType()):
            raise QgsProcessingException(self.tr(
                "ELEVATION 1 (the feature's own z) needs a layer with z values; INPUT "
                "'{0}' has none ({1}). Choose ELEVATION 0 (the DEM's surface) or 2.").format(
                    source.sourceName(), QgsWkbTypes.displayString(source.wkbType())))
        if label_field and label_field not in source.fields().names():
            raise QgsProcessingException(self.tr(
                "LABEL_FIELD: INPUT has no field '{0}'.").format(label_field))
        if label_field and kind != placement_styles.POINTS:
            feedback.pushInfo(self.tr("LABEL_FIELD labels points only; the placed lines are "
                                      "not labelled."))
            label_field = None
        if source.featureCount() == 0:
            raise QgsProcessingException(self.tr(
                "INPUT: the layer '{0}' has no features: nothing to place.").format(
                    source.sourceName()))

        dem_layer = self._dem_layer(parameters, context, record)
        dem, valid = self._dem(dem_layer, record, steps)
        try:
            frame = frame_for(record, dem, valid)
        except (ValueError, KeyError) as error:  # the record and the DEM disagree
            raise QgsProcessingException(self.tr(
                "SKETCH: the view of '{0}' cannot be rebuilt from its DEM: {1}").format(
                    sketch_layer.name(), error)) from None
        if frame is None:
            raise QgsProcessingException(self.tr(
                "SKETCH: '{0}' is a panorama layout; placing layers into a panorama needs the "
                "panorama's placement (core.panorama.placement_frame), which this version of "
                "Terrain Sketch does not have yet.").format(sketch_layer.name()))
        steps.setCurrentStep(1)
        self._check(steps)

        if source.sourceCrs().isValid() and dem_layer.crs().isValid():
            transform = QgsCoordinateTransform(source.sourceCrs(), dem_layer.crs(),
                                               context.transformContext())
        else:  # no CRS on one side: coordinates taken as they are
            transform = QgsCoordinateTransform()
            feedback.pushWarning(self.tr(
                "INPUT or the DEM has no CRS: INPUT's coordinates are taken as the DEM's."))
        features, geometries = self._read(source, transform, steps)
        self._check_overlap(source, geometries, dem_layer)
        steps.setCurrentStep(2)
        self._check(steps)

        fields = QgsFields()
        for field in source.fields():
            if field.name() == placement_styles.VISIBLE_FIELD:
                continue
            if field.name().lower() == "fid":
                # A GeoPackage's feature id: a feature may give two (visible and hidden),
                # which must not share one; kept under another name.
                field = QgsField(field)
                field.setName("source_fid")
            fields.append(field)
        if placement_styles.VISIBLE_FIELD in source.fields().names():
            feedback.pushWarning(self.tr(
                "INPUT has a field 'visible'; the output's 'visible' is the placement's."))
        keep = [i for i, field in enumerate(source.fields())
                if field.name() != placement_styles.VISIBLE_FIELD]
        fields.append(QgsField(placement_styles.VISIBLE_FIELD, FIELD_BOOL))
        multi = QgsWkbTypes.isMultiType(source.wkbType())
        if kind == placement_styles.POINTS:
            wkb = QgsWkbTypes.Type.MultiPoint if multi else QgsWkbTypes.Type.Point
        else:
            wkb = QgsWkbTypes.Type.MultiLineString
        crs = sketch_layer.crs()
        if not crs.isValid():
            crs = QgsCoordinateReferenceSystem(record.get("layout_crs_authid", "")) \
                if record.get("layout_crs_authid") else QgsCoordinateReferenceSystem()
        sink, dest_id = self.parameterAsSink(parameters, self.OUTPUT, context, fields, wkb, crs)
        if sink is None:
            raise QgsProcessingException(self.invalidSinkError(parameters, self.OUTPUT))

        if kind == placement_styles.POINTS:
            report = self._place_points(frame, features, geometries, keep, fields, sink, mode,
                                        offset, keep_hidden, multi, steps)
        else:
            report = self._place_lines(frame, features, geometries, keep, fields, sink, mode,
                                       offset, keep_hidden, steps)
        self._check(steps)
        self._log(report, kind, record, source, keep_hidden, steps)
        self._style = (dest_id, kind, label_field)
        steps.setProgress(100)
        return {self.OUTPUT: dest_id}

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        if self._style is not None:
            placement_styles.style_output(*self._style, context, feedback)
        return {}

    def _check(self, feedback):
        self.check_cancelled(feedback)
        self.check_cancelled(getattr(self, "_parent_feedback", None))

    # ------------------------------------------------------------------ inputs

    def _kind(self, source):
        geometry = QgsWkbTypes.geometryType(source.wkbType())
        if geometry == _geometry_type("Point"):
            return placement_styles.POINTS
        if geometry in (_geometry_type("Line"), _geometry_type("Polygon")):
            return placement_styles.LINES
        raise QgsProcessingException(self.tr(
            "INPUT has no geometries ({0}); give a layer of points, lines or polygons.").format(
                QgsWkbTypes.displayString(source.wkbType())))

    def _dem_layer(self, parameters, context, record):
        given = input_guard.load_raster_layer(self, parameters, self.DEM, context)
        if given is not None:
            if not given.isValid():
                raise QgsProcessingException(self.invalidRasterError(parameters, self.DEM))
            return given
        recorded = record["dem"]["source"]
        with no_new_sidecars(source_path(recorded)):
            layer = QgsRasterLayer(recorded, "DEM of the sketch", "gdal")
        if not layer.isValid():
            raise QgsProcessingException(self.tr(
                "DEM: the DEM the layout records ('{0}') cannot be opened: it may have moved "
                "or been deleted. Give it as DEM.").format(recorded))
        return layer

    def _dem(self, dem_layer, record, feedback):
        """The DEM band as the sketch read it, checked against the record."""
        want = record["dem"]
        band = int(want["band"])
        if not 1 <= band <= dem_layer.bandCount():
            raise QgsProcessingException(self.tr(
                "DEM: '{0}' has {1} band(s); the sketch was drawn from band {2}.").format(
                    dem_layer.source(), dem_layer.bandCount(), band))
        shape = [dem_layer.height(), dem_layer.width()]
        if shape != list(want["shape"]):
            raise QgsProcessingException(self.tr(
                "DEM: '{0}' does not match the view record of SKETCH: its grid is {1} x {2} "
                "cells (columns x rows), the record's {3} x {4}. Give the DEM the sketch was "
                "drawn from.").format(dem_layer.source(), shape[1], shape[0], want["shape"][1],
                                      want["shape"][0]))
        dem, valid, info = dem_reading.read_dem(dem_layer, band, feedback, want["z_factor"])
        geotransform = [float(g) for g in info.geotransform]
        cell = max(abs(geotransform[1]), abs(geotransform[5]))
        if any(abs(a - b) > 1e-9 * max(cell, 1e-12) + 1e-12 * abs(b)
               for a, b in zip(geotransform, want["geotransform"])):
            raise QgsProcessingException(self.tr(
                "DEM: '{0}' does not match the view record of SKETCH: it lies elsewhere "
                "(geotransform {1}, the record's {2}). Give the DEM the sketch was drawn "
                "from.").format(dem_layer.source(), _numbers(geotransform),
                                _numbers(want["geotransform"])))
        if view_record.dem_digest(dem, valid) != want["digest"]:
            raise QgsProcessingException(self.tr(
                "DEM: the elevations of '{0}' (band {1}) are not those the sketch was drawn "
                "from (the view record's digest differs: the DEM was edited, or its nodata "
                "settings changed). Give the DEM the sketch was drawn from, or sketch "
                "again.").format(dem_layer.source(), band))
        return dem, valid

    def _check_overlap(self, source, geometries, dem_layer):
        """Refuse a layer that lies entirely off the DEM (another CRS, wrong coordinates):
        the bounding box of its vertices in the DEM's CRS misses the DEM's extent."""
        extent = dem_layer.extent()
        boxes = [(c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max())
                 for parts in geometries for _, c in parts
                 if c.size and np.isfinite(c[:, :2]).all()]
        if boxes:
            box = np.array(boxes)
            x0, y0 = box[:, 0].min(), box[:, 1].min()
            x1, y1 = box[:, 2].max(), box[:, 3].max()
            if (x0 <= extent.xMaximum() and extent.xMinimum() <= x1
                    and y0 <= extent.yMaximum() and extent.yMinimum() <= y1):
                return
            where = "{0:.3f},{1:.3f} : {2:.3f},{3:.3f}".format(x0, y0, x1, y1)
        else:
            where = self.tr("(not computable: the transformation failed)")
        raise QgsProcessingException(self.tr(
            "INPUT: '{0}' lies entirely outside the DEM of the sketch (its extent in the "
            "DEM's CRS {1} is {2}; the DEM's is {3}). Check the layer's CRS, or place it "
            "into a sketch of the DEM it lies on.").format(
                source.sourceName(), dem_layer.crs().authid() or "(none)", where,
                extent.toString(3)))

    def _read(self, source, transform, feedback):
        """Features and their parts [(kind, (N, 3) array)] in the DEM's CRS."""
        features, geometries = [], []
        total = max(source.featureCount(), 1)
        request = QgsFeatureRequest()
        for n, feature in enumerate(source.getFeatures(request)):
            geometry = feature.geometry()
            parts = []
            if geometry is not None and not geometry.isNull():
                geometry = type(geometry)(geometry)
                try:
                    geometry.transform(transform)
                    parts = geometry_arrays.parts_of(geometry)
                except QgsCsException:
                    parts = []
            features.append(feature)
            geometries.append(parts)
            if n % 1000 == 0:
                feedback.setProgress(100.0 * n / total)
                self._check(feedback)
        return features, geometries

    # ------------------------------------------------------------------ placing

    def _place_points(self, frame, features, geometries, keep, fields, sink, mode, offset,
                      keep_hidden, multi, feedback):
        owner, xyz = [], []
        for i, parts in enumerate(geometries):
            for _, coords in parts:
                owner.append(np.full(coords.shape[0], i))
                xyz.append(coords)
        owner = np.concatenate(owner) if owner else np.zeros(0, np.int64)
        xyz = np.concatenate(xyz) if xyz else np.zeros((0, 3))
        done = place_points(frame, xyz[:, 0], xyz[:, 1],
                                      xyz[:, 2] if mode == placement.OWN_Z else None, mode,
                                      offset)
        feedback.setProgress(50)
        report = {"features": len(features), "dropped": 0, "cut": 0, "hidden": 0,
                  "written": 0, "points": int(owner.size), "placed": int(done.placed.sum()),
                  "visible": int(done.visible.sum())}
        order = np.argsort(owner, kind="stable")
        bounds = np.searchsorted(owner[order], np.arange(len(features) + 1))
        for i, feature in enumerate(features):
            mine = order[bounds[i]:bounds[i + 1]]
            placed = mine[done.placed[mine]]
            if placed.size == 0:
                report["dropped"] += 1
                continue
            if placed.size < mine.size:
                report["cut"] += 1
            attributes = [feature.attributes()[j] for j in keep]
            written = False
            for flag in (True, False):
                chosen = placed[done.visible[placed] == flag]
                if chosen.size == 0 or (not flag and not keep_hidden):
                    continue
                xy = np.column_stack((done.x[chosen], done.y[chosen]))
                out = QgsFeature(fields)
                out.setAttributes(attributes + [flag])
                out.setGeometry(geometry_arrays.points(xy, multi))
                sink.addFeature(out, QgsFeatureSink.Flag.FastInsert)
                written = True
            report["written"] += written
            if not done.visible[placed].any():
                report["hidden"] += 1
            if i % 1000 == 0:
                self._check(feedback)
        return report

    def _place_lines(self, frame, features, geometries, keep, fields, sink, mode, offset,
                     keep_hidden, feedback):
        part_owner, coords, lengths = [], [], []
        for i, parts in enumerate(geometries):
            for _, part in parts:
                part_owner.append(i)
                coords.append(part)
                lengths.append(part.shape[0])
        part_owner = np.asarray(part_owner, dtype=np.int64)
        xyz = np.concatenate(coords) if coords else np.zeros((0, 3))
        offsets = np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)
        done = place_lines(frame, xyz[:, 0], xyz[:, 1], offsets,
                                     xyz[:, 2] if mode == placement.OWN_Z else None, mode,
                                     offset, keep_hidden)
        feedback.setProgress(60)
        report = {"features": len(features), "dropped": 0, "cut": 0, "hidden": 0,
                  "written": 0}
        piece_owner = part_owner[done.part] if done.part.size else np.zeros(0, np.int64)
        order = np.lexsort((~done.visible, piece_owner))
        bounds = np.searchsorted(piece_owner[order], np.arange(len(features) + 1))
        placed_feature = np.zeros(len(features), bool)
        cut_feature = np.zeros(len(features), bool)
        if part_owner.size:
            placed_feature[part_owner[done.placed]] = True
            cut_feature[part_owner[done.cut]] = True
        for i, feature in enumerate(features):
            if not placed_feature[i]:
                report["dropped"] += 1
                continue
            report["cut"] += bool(cut_feature[i])
            mine = order[bounds[i]:bounds[i + 1]]
            attributes = [feature.attributes()[j] for j in keep]
            any_visible = False
            for flag in (True, False):
                chosen = mine[done.visible[mine] == flag]
                if chosen.size == 0:
                    continue
                any_visible |= flag
                parts = [done.xy[done.offsets[p]:done.offsets[p + 1]] for p in chosen]
                out = QgsFeature(fields)
                out.setAttributes(attributes + [flag])
                out.setGeometry(geometry_arrays.multi_line(parts))
                sink.addFeature(out, QgsFeatureSink.Flag.FastInsert)
            if mine.size:
                report["written"] += 1
            if not any_visible:
                report["hidden"] += 1
            if i % 1000 == 0:
                feedback.setProgress(60 + 40.0 * i / max(len(features), 1))
                self._check(feedback)
        return report

    def _log(self, report, kind, record, source, keep_hidden, feedback):
        feedback.pushInfo(self.tr("Placed into {0} (vertical exaggeration {1:g}).").format(
            view_record.describe(record), record["vertical_exaggeration"]))
        if kind == placement_styles.POINTS:
            feedback.pushInfo(self.tr(
                "Points placed: {0} of {1}, {2} of them visible.").format(
                    report["placed"], report["points"], report["visible"]))
        feedback.pushInfo(self.tr(
            "Features written: {0} of {1}; {2} hidden entirely{3}.").format(
                report["written"], report["features"], report["hidden"],
                self.tr(" (kept with visible = false)") if keep_hidden
                else self.tr(" (dropped: HIDDEN 0)")))
        if report["dropped"] or report["cut"]:
            feedback.pushWarning(self.tr(
                "Features dropped: {0}, they lie outside the DEM or over nodata (no elevation); "
                "{1} others lost parts there.").format(report["dropped"], report["cut"]))
        if report["written"] == 0:
            feedback.pushWarning(self.tr(
                "Nothing of '{0}' is visible in the sketch: the output is empty.").format(
                    source.sourceName()))


def _geometry_type(name):
    """QgsWkbTypes.PointGeometry (3.22) or Qgis.GeometryType.Point (3.30 on, 4.x)."""
    if hasattr(QgsWkbTypes, name + "Geometry"):
        return getattr(QgsWkbTypes, name + "Geometry")
    from qgis.core import Qgis

    return getattr(Qgis.GeometryType, name)


def _numbers(values):
    return "(" + ", ".join("{0:.10g}".format(v) for v in values) + ")"
