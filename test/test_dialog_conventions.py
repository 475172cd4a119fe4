"""The algorithms' dialogs follow QGIS's conventions (issue 12, item 2): every parameter of every
algorithm the provider offers has help (new algorithms are checked too), labels short enough for
QGIS's default dialog, the sketch dialog opens on what a first sketch needs and keeps the rest under
Advanced."""
import pytest

# What a first sketch needs (the list, with "Tolerances as", which says what the
# tolerance numbers mean); everything else of the sketch is Advanced.
SKETCH_FIRST = ["INPUT", "BAND", "Z_FACTOR", "VIEW", "TOLERANCE_MODE",
                "DRAW_POS_PARALLEL", "TOL_POS_PARALLEL", "DRAW_POS_ORTHOGONAL",
                "TOL_POS_ORTHOGONAL", "DRAW_NEG_ORTHOGONAL", "TOL_NEG_ORTHOGONAL",
                "DRAW_NEG_PARALLEL", "TOL_NEG_PARALLEL", "VERTICAL_EXAGGERATION",
                "PROFILE_SEPARATION"]
# The dialog shows a label over each field, and a label does not wrap: a longer one makes the
# whole panel scroll sideways, pushing the drop-down arrows out of view.  A new user gets QGIS's
# default dialog, 688 px wide in a fresh profile (QGIS 3.22 under xvfb), whose parameter panel
# is 376 px.  Measured there, labels take 6.2 to 6.7 px a character: 52 characters (with
# " [optional]") fit, 56 already scrolled.  The Advanced box takes 33 px more (its label starts
# 17 px in and the box has a margin on the right), so 48 there; 52 in it scrolled by 8 px.
LONGEST_LABEL = 52
LONGEST_ADVANCED_LABEL = 48


def _algorithms(provider):
    algorithms = provider.algorithms()
    assert len(algorithms) >= 7
    return algorithms


def test_every_parameter_of_every_algorithm_has_help(terrain_sketch_provider):
    from qgis.core import QgsProcessingParameterDefinition

    if not hasattr(QgsProcessingParameterDefinition, "setHelp"):
        pytest.skip("QGIS before 3.16 has no parameter help")
    missing = [(alg.id(), d.name()) for alg in _algorithms(terrain_sketch_provider)
               for d in alg.parameterDefinitions() if len(d.help().strip()) < 20]
    assert not missing


def test_labels_fit_the_dialog(terrain_sketch_provider):
    from qgis.core import QgsProcessingParameterDefinition

    from terrain_sketch.algorithms import common_parameters as common

    optional = QgsProcessingParameterDefinition.Flag.FlagOptional
    too_long = []
    for alg in _algorithms(terrain_sketch_provider):
        for d in alg.parameterDefinitions():
            label = d.description() + (" [optional]" if d.flags() & optional else "")
            if len(label) > (LONGEST_ADVANCED_LABEL if common.is_advanced(d) else LONGEST_LABEL):
                too_long.append((alg.id(), d.name(), label))
    assert not too_long


def test_the_sketch_dialog_opens_on_a_first_sketch(terrain_sketch_provider):
    from terrain_sketch.algorithms import common_parameters as common

    alg = terrain_sketch_provider.algorithm("sketch")
    inputs = [d for d in alg.parameterDefinitions() if not d.isDestination()]
    first = [d.name() for d in inputs if not common.is_advanced(d)]
    assert first == SKETCH_FIRST and len(first) <= 16
    advanced = {d.name() for d in inputs if common.is_advanced(d)}
    assert {"METRIC", "RATING", "SIMPLIFY_METHOD", "SIMPLIFY_TOLERANCE", "HORIZON", "AZIMUTH",
            "DEPTH_CUEING", "DEPTH_DETAIL", "NEG_PARALLEL_SYMBOL"} <= advanced
    assert {n for n in advanced if n.startswith("EXTEND_")} == {
        side + key for side in ("EXTEND_LEFT_", "EXTEND_RIGHT_")
        for key in ("POS_PARALLEL", "POS_ORTHOGONAL", "NEG_ORTHOGONAL", "NEG_PARALLEL")}
    assert not any(common.is_advanced(d) for d in alg.destinationParameterDefinitions())


def test_the_helpers_for_new_algorithms(qgis_app):
    """common_parameters.add / with_help / advanced: what placelayer, summits, panorama and
    animate use to define their parameters."""
    from qgis.core import QgsProcessingAlgorithm, QgsProcessingParameterNumber

    from terrain_sketch.algorithms import common_parameters as common

    class Algorithm(QgsProcessingAlgorithm):
        def initAlgorithm(self, config=None):  # noqa: N802
            common.add(self, QgsProcessingParameterNumber("A", "A"), "Help of A.")
            common.add(self, QgsProcessingParameterNumber("B", "B"), "Help of B.",
                       is_rarely_changed=True)

    alg = Algorithm()
    alg.initAlgorithm()
    a, b = alg.parameterDefinition("A"), alg.parameterDefinition("B")
    assert (a.help(), b.help()) == ("Help of A.", "Help of B.")
    assert not common.is_advanced(a) and common.is_advanced(b)
    c = common.advanced(common.with_help(QgsProcessingParameterNumber("C", "C"), "Help."))
    assert common.is_advanced(c) and c.help() == "Help."
    assert "Help." in c.toolTip()  # what the dialog shows on hovering the field


def test_every_decimal_number_field_says_how_many_digits_it_shows(terrain_sketch_provider):
    """The dialog shows a decimal number with 6 digits unless told (1.000000 for a z factor of
    1, 297.000000 for a page width): every such field of every algorithm is told."""
    from qgis.core import QgsProcessingParameterNumber

    untold = [(alg.id(), d.name()) for alg in _algorithms(terrain_sketch_provider)
              for d in alg.parameterDefinitions()
              if isinstance(d, QgsProcessingParameterNumber)
              and d.dataType() == QgsProcessingParameterNumber.Type.Double
              and "decimals" not in (d.metadata().get("widget_wrapper") or {})]
    assert not untold
