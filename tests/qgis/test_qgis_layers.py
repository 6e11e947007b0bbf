"""The outputs QGIS loads, in real QGIS: their names after the input and what differs, their
order in the layer tree, and their styles (landform colours, scale-dependent rules)."""
import pytest

from paths import DEMO

qgis_core = pytest.importorskip("qgis.core", reason="needs PyQGIS (QGIS's Python)")
pytestmark = pytest.mark.qgis

from qgis.core import (  # noqa: E402
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingFeatureSourceDefinition,
    QgsProject,
    QgsVectorLayer,
)
from qgis.PyQt.QtCore import QVariant  # noqa: E402

from qgis_helpers import Recording, memory_layer  # noqa: E402


def test_loaded_outputs_get_names_and_styles(qgis_app):
    alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    params = {"INPUT": DEMO, "ELEVATION_FIELD": "elev"}
    # ask QGIS to load the outputs, as the toolbox does
    for key in ("SKELETON", "PRUNED", "ARCS", "CRUST", "SPHERES", "NODES", "VALLEYS", "RIDGES"):
        params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", QgsProject.instance())
    result, ok = alg.run(params, context, Recording())
    assert ok
    details = context.layersToLoadOnCompletion()
    names = sorted(d.name for d in details.values())
    stem = "baranja_contours_10m — "
    assert names == sorted([stem + n + " 1:50 000" for n in ("arcs between levels", "contours as labelled", "nodes",
                                                              "pruned branches", "skeleton", "spheres")]
                           + [stem + "ridges 1:50 000", stem + "valleys 1:50 000"])
    project = QgsProject.instance()
    ticked, line_colours = {}, {}
    for dest, d in details.items():
        lyr = context.getMapLayer(dest)
        # as QGIS loads a result: into the project, then the post-processor
        context.temporaryLayerStore().takeMapLayer(lyr)
        project.addMapLayer(lyr)
        d.postProcessor().postProcessLayer(lyr, context, Recording())
        ticked[d.name] = project.layerTreeRoot().findLayer(lyr.id()).itemVisibilityChecked()
        if d.name in (stem + "valleys 1:50 000", stem + "ridges 1:50 000"):
            # one colour each, wider with the Strahler order, main lines drawn on top
            renderer = lyr.renderer()
            assert renderer.type() == "singleSymbol" and renderer.orderByEnabled()
            width = renderer.symbol().symbolLayer(0).dataDefinedProperties().property(
                qgis_core.QgsSymbolLayer.PropertyStrokeWidth)
            by_order = {}
            for f in lyr.getFeatures():
                expr = qgis_core.QgsExpressionContextUtils.createFeatureBasedContext(f, lyr.fields())
                by_order.setdefault(f["order"], width.valueAsDouble(expr)[0])
            orders = sorted(by_order)
            assert len(orders) >= 2 and all(by_order[a] < by_order[b] for a, b in zip(orders, orders[1:]))
            line_colours[d.name] = renderer.symbol().color()
            continue
        assert lyr.renderer3D() is not None and lyr.renderer3D().type() == "vector"
        from qgis._3d import Qgs3DTypes
        assert lyr.renderer3D().symbol().altitudeClamping() == Qgs3DTypes.AltClampAbsolute   # the features' own Z
        decimal = [i for i, f in enumerate(lyr.fields()) if f.type() == QVariant.Double]
        assert decimal
        for i in decimal:
            setup = lyr.editorWidgetSetup(i)
            assert setup.type() == "Range" and setup.config()["Precision"] == 2
        # the attribute table shows them rounded
        feat = next(lyr.getFeatures())
        field = lyr.fields().at(decimal[0])
        formatter = QgsApplication.fieldFormatterRegistry().fieldFormatter(setup.type())
        shown = formatter.representValue(lyr, decimal[0], lyr.editorWidgetSetup(decimal[0]).config(), None,
                                         feat[field.name()])
        assert len(shown.replace(",", "").split(".")[-1]) == 2, shown
        if d.name.endswith("— skeleton 1:50 000"):
            # ridges and valleys in two colours (SPEC §15's landform)
            renderer = lyr.renderer()
            assert renderer.type() == "RuleRenderer"
            rules = renderer.rootRule().children()
            colours = {r.filterExpression().split("'")[1]: r.symbol().color().name() for r in rules}
            assert {"ridge", "valley"} <= set(colours) and colours["ridge"] != colours["valley"]
            assert {f["landform"] for f in lyr.getFeatures()} <= set(colours)
            # the class is the line style: wide solid internal, thinner dashed external
            props = rules[0].symbol().symbolLayer(0).dataDefinedProperties()
            width = props.property(qgis_core.QgsSymbolLayer.PropertyStrokeWidth)
            dash = props.property(qgis_core.QgsSymbolLayer.PropertyCustomDash)
            widths, dashes = {}, {}
            for f in lyr.getFeatures():
                expr = qgis_core.QgsExpressionContextUtils.createFeatureBasedContext(f, lyr.fields())
                widths.setdefault(f["class"], width.valueAsDouble(expr)[0])
                dashes.setdefault(f["class"], dash.valueAsString(expr)[0])
            assert widths["internal"] > widths["external"] > 0
            assert len(set(dashes.values())) == 3 and dashes["internal"].endswith(";0"), dashes   # solid
        elif d.name.endswith("— nodes 1:50 000"):
            renderer = lyr.renderer()
            assert renderer.type() == "RuleRenderer"
            rules = renderer.rootRule().children()
            shown = {r.filterExpression().split("'")[1]: r for r in rules}
            assert {"summit", "pit", "junction", "end"} <= set(shown)
            assert {f["kind"] for f in lyr.getFeatures()} <= set(shown)
            assert shown["summit"].symbol().color().name() != shown["pit"].symbol().color().name()
            assert shown["summit"].symbol().size() > shown["junction"].symbol().size()
        else:
            assert lyr.renderer().type() == "singleSymbol"
            if "pruned" in d.name:
                assert lyr.renderer().symbol().color().name() == "#b4b4b4"
    # the structure lines read first: the per-level skeleton and its nodes are there, unticked
    assert ticked[stem + "valleys 1:50 000"] and ticked[stem + "ridges 1:50 000"]
    assert not any(ticked[stem + n + " 1:50 000"] for n in ("skeleton", "nodes", "pruned branches"))
    valley_colour, ridge_colour = line_colours[stem + "valleys 1:50 000"], line_colours[stem + "ridges 1:50 000"]
    assert valley_colour.blue() > valley_colour.red() and ridge_colour.red() > ridge_colour.blue()
    for lyr in list(project.mapLayers().values()):
        project.removeMapLayer(lyr.id())


@pytest.mark.parametrize("load_order", ["as given", "reversed", "structure lines first", "structure lines last"])
def test_a_runs_layers_stand_in_one_order_in_the_layer_tree_whatever_order_qgis_loads_them(qgis_app, load_order):
    """QGIS loads a run's results in an order of its own (by their temporary names); in the tree
    they end up valleys, ridges, nodes, skeleton, pruned branches, arcs, top to bottom, beside a
    layer that was there before, in a results group too."""
    lyr = QgsVectorLayer(f"{DEMO}|layername=contours", "baranja", "ogr")
    project = QgsProject.instance()
    project.addMapLayer(lyr)
    try:
        lyr.selectByIds([f.id() for f in lyr.getFeatures() if f["elev"] >= 190])
        alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:skeleton3d")
        context = QgsProcessingContext()
        context.setProject(project)
        params = {"INPUT": QgsProcessingFeatureSourceDefinition(lyr.id(), True)}
        for key in ("SKELETON", "PRUNED", "ARCS", "NODES", "VALLEYS", "RIDGES"):
            params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", project)
        result, ok = alg.run(params, context, Recording())
        assert ok
        details = list(context.layersToLoadOnCompletion().items())
        kinds = {dest: d.name.split(" — ")[1].split(" 1:")[0] for dest, d in details}
        order = {"as given": details, "reversed": details[::-1],
                 "structure lines first": sorted(details, key=lambda t: kinds[t[0]] not in ("valleys", "ridges")),
                 "structure lines last": sorted(details, key=lambda t: kinds[t[0]] in ("valleys", "ridges"))}
        group = project.layerTreeRoot().insertGroup(0, "results") if load_order == "reversed" else None
        for dest, d in order[load_order]:
            out = context.getMapLayer(dest)
            d.setOutputLayerName(out)          # as QGIS loads a result
            context.temporaryLayerStore().takeMapLayer(out)
            if group is not None:          # Processing's "results group" setting: appended to the group
                project.addMapLayer(out, False)
                group.addLayer(out)
            else:
                project.addMapLayer(out)
            d.postProcessor().postProcessLayer(out, context, Recording())
        parent = group or project.layerTreeRoot()
        tree = [n.layer().name() for n in parent.children()]
        assert tree[:6] == ["baranja — valleys 1:50 000", "baranja — ridges 1:50 000", "baranja — nodes 1:50 000",
                            "baranja — skeleton 1:50 000", "baranja — pruned branches 1:50 000",
                            "baranja — arcs between levels 1:50 000"], tree
        if group is None:
            assert tree[6:] == ["baranja"], tree          # the input stays where it was, below
        checked = {n.layer().name(): n.itemVisibilityChecked() for n in parent.findLayers()}
        assert [name for name, on in checked.items() if on] == ["baranja — valleys 1:50 000",
                                                                 "baranja — ridges 1:50 000"] + (
            [] if group else ["baranja"])
    finally:
        for other in list(project.mapLayers().values()):
            project.removeMapLayer(other.id())
        project.layerTreeRoot().removeAllChildren()


def loaded_names(alg_id, params, outputs):
    """The layer-tree names QGIS would give the ``outputs`` of one run (loaded as the toolbox does)."""
    alg = QgsApplication.processingRegistry().createAlgorithmById(alg_id)
    context = QgsProcessingContext()
    context.setProject(QgsProject.instance())
    params = dict(params)
    for key in outputs:
        params[key] = qgis_core.QgsProcessingOutputLayerDefinition("TEMPORARY_OUTPUT", QgsProject.instance())
    result, ok = alg.run(params, context, Recording())
    assert ok
    # a temporary output is always given the name (QGIS would name it after its file, OUTPUT)
    assert all(context.layerToLoadOnCompletionDetails(result[key]).forceName for key in outputs)
    return [context.layerToLoadOnCompletionDetails(result[key]).name for key in outputs]


def test_loaded_layers_are_named_after_the_input_and_what_differs(qgis_app, tmp_path):
    """Three runs with other parameters load three names, not "Skeleton (1:50000)" thrice."""
    lyr = QgsVectorLayer(f"{DEMO}|layername=contours", "baranja", "ogr")
    QgsProject.instance().addMapLayer(lyr)
    try:
        lyr.selectByIds([f.id() for f in lyr.getFeatures() if f["elev"] >= 190])
        src = QgsProcessingFeatureSourceDefinition(lyr.id(), True)
        skel = "terrainskeleton:skeleton3d"
        assert loaded_names(skel, {"INPUT": src}, ["SKELETON", "NODES"]) == [
            "baranja — skeleton 1:50 000", "baranja — nodes 1:50 000"]
        assert loaded_names(skel, {"INPUT": src, "TARGET_SCALE": 25000}, ["SKELETON"]) == [
            "baranja — skeleton 1:25 000"]
        assert loaded_names(skel, {"INPUT": src, "SOURCE_SCALE": 5000, "SVO_DIAMETER": 0.5}, ["SKELETON"]) == [
            "baranja — skeleton 1:5 000 → 1:50 000 D 0.5 mm"]
        assert loaded_names(skel, {"INPUT": src, "THRESHOLD": 40}, ["SKELETON"]) == ["baranja — skeleton residual ≥ 40"]
        # the structure lines follow the kept skeleton (the demo's valley lines differ between
        # 1:25 000 and 1:50 000): named after its pruning, and their own minimum area when given
        assert loaded_names(skel, {"INPUT": src, "THRESHOLD": 40}, ["SKELETON", "VALLEYS", "RIDGES"]) == [
            "baranja — skeleton residual ≥ 40", "baranja — valleys residual ≥ 40", "baranja — ridges residual ≥ 40"]
        assert loaded_names(skel, {"INPUT": src, "TARGET_SCALE": 25000}, ["SKELETON", "VALLEYS"]) == [
            "baranja — skeleton 1:25 000", "baranja — valleys 1:25 000"]
        assert loaded_names(skel, {"INPUT": src, "MIN_AREA": 250000}, ["SKELETON", "VALLEYS"]) == [
            "baranja — skeleton 1:50 000", "baranja — valleys 1:50 000 area ≥ 250000"]
        gen = "terrainskeleton:liopenshaw"
        assert loaded_names(gen, {"INPUT": src, "TARGET_SCALE": 100000}, ["OUTPUT"]) == [
            "baranja — generalized 1:100 000"]
        assert loaded_names(gen, {"INPUT": src, "METHOD": 1, "TOPOLOGY": False}, ["OUTPUT"]) == [
            "baranja — generalized 1:50 000 (raster) crossings allowed"]
        dem = {"INPUT": src, "RESOLUTION": 50, "OUTPUT": str(tmp_path / "d.tif")}
        context = QgsProcessingContext()
        context.setProject(QgsProject.instance())
        alg = QgsApplication.processingRegistry().createAlgorithmById("terrainskeleton:contourdem")
        for extra, name in (({}, "baranja — DEM 50 m"), ({"CAP": 0}, "baranja — DEM 50 m plain TIN")):
            out = dem["OUTPUT"]
            context.addLayerToLoadOnCompletion(
                out, QgsProcessingContext.LayerDetails("DEM", QgsProject.instance(), "OUTPUT"))
            _, ok = alg.run({**dem, **extra}, context, Recording())
            assert ok and context.layerToLoadOnCompletionDetails(out).name == name
    finally:
        QgsProject.instance().removeMapLayer(lyr.id())


def test_skeleton_without_landform_is_graduated_by_level(qgis_app):
    """An output without ``landform`` (an older file restyled) is coloured by level: every level
    in exactly one of at most 8 classes, bounded by levels, distinct colours."""
    from terrain_skeleton.algorithms.styles import skeleton_renderer
    levels = [100.5 + 10 * k for k in range(12)]
    lyr = memory_layer("LineStringZ?crs=EPSG:32634&field=elevation:double&field=class:string",
                       [(f"LINESTRINGZ(0 {k} {z}, 5 {k} {z})", [z, "internal"]) for k, z in enumerate(levels)])
    renderer = skeleton_renderer(lyr)
    assert renderer.type() == "graduatedSymbol" and renderer.classAttribute() == "elevation"
    ranges = renderer.ranges()
    assert 1 < len(ranges) <= 8
    for z in levels:
        assert sum(r.lowerValue() <= z <= r.upperValue() for r in ranges) == 1, z
    assert ranges[0].lowerValue() == levels[0] and ranges[-1].upperValue() == levels[-1]
    assert len({r.symbol().color().name() for r in ranges}) == len(ranges)


def drawn_at(lyr, renderer, scale):
    """The values of ``name`` of the features ``renderer`` draws at map scale 1:``scale``, as a
    map canvas evaluates it (the map's scope gives @map_scale)."""
    from qgis.core import QgsExpressionContext, QgsExpressionContextUtils, QgsMapSettings, QgsRenderContext
    from qgis.PyQt.QtCore import QSize
    settings = QgsMapSettings()
    settings.setLayers([lyr])
    settings.setDestinationCrs(lyr.crs())
    settings.setOutputSize(QSize(1000, 1000))
    e = lyr.extent()
    settings.setExtent(e)
    # the extent of a 1000 px map at that scale, centred on the layer
    half = scale * 1000 / settings.outputDpi() * 0.0254 / 2
    c = e.center()
    settings.setExtent(qgis_core.QgsRectangle(c.x() - half, c.y() - half, c.x() + half, c.y() + half))
    context = QgsRenderContext.fromMapSettings(settings)
    expr = QgsExpressionContext()
    expr.appendScope(QgsExpressionContextUtils.mapSettingsScope(settings))
    expr.appendScope(QgsExpressionContextUtils.layerScope(lyr))
    context.setExpressionContext(expr)
    assert context.rendererScale() == pytest.approx(scale, rel=0.02)
    renderer.startRender(context, lyr.fields())
    out = set()
    for f in lyr.getFeatures():
        context.expressionContext().setFeature(f)
        if renderer.willRenderFeature(f, context):
            out.add(f["name"])
    renderer.stopRender(context)
    return out


def test_skeleton_with_landform_field_is_coloured_by_landform_and_follows_the_scale(qgis_app):
    """Ridges and valleys in two colours. Internal branches are drawn at every scale; another
    branch where its residual reaches 10 mm and its length 4 mm on the map: at 1:25 000, 250 m
    and 100 m (worked by hand for these four branches)."""
    from terrain_skeleton.algorithms.styles import skeleton_renderer
    fields = ("LineStringZ?crs=EPSG:32634&field=elevation:double&field=class:string&field=landform:string"
              "&field=residual_min:double&field=length:double&field=name:string")
    lyr = memory_layer(fields, [
        ("LINESTRINGZ(0 0 10, 5 5 10)", [10.0, "internal", "ridge", 40.0, 7.0, "short internal"]),
        ("LINESTRINGZ(9 0 20, 509 1 20)", [20.0, "external", "valley", 1000.0, 500.0, "main external"]),
        ("LINESTRINGZ(9 5 20, 19 5 20)", [20.0, "external", "ridge", 40.0, 10.0, "short external"]),
        ("LINESTRINGZ(0 9 30, 150 9 30)", [30.0, "background", "valley", None, 150.0, "background"])])
    renderer = skeleton_renderer(lyr)
    assert renderer.type() == "RuleRenderer"
    colours = {r.filterExpression().split("'")[1]: r.symbol().color().name() for r in renderer.rootRule().children()}
    assert {"ridge", "valley"} <= set(colours) and colours["ridge"] != colours["valley"]
    assert drawn_at(lyr, renderer, 25000) == {"short internal", "main external", "background"}
    assert drawn_at(lyr, renderer, 100000) == {"short internal", "main external"}
    assert drawn_at(lyr, renderer, 1000) == {"short internal", "main external", "short external", "background"}


def test_nodes_junctions_and_ends_appear_when_zoomed_in(qgis_app):
    from terrain_skeleton.algorithms.styles import nodes_renderer
    lyr = memory_layer("PointZ?crs=EPSG:32634&field=kind:string&field=name:string",
                       [(f"POINTZ({k} 0 10)", [kind, kind])
                        for k, kind in enumerate(("summit", "pit", "junction", "end"))])
    renderer = nodes_renderer(50000)
    assert drawn_at(lyr, renderer, 25000) == {"summit", "pit"}
    assert drawn_at(lyr, renderer, 5000) == {"summit", "pit", "junction", "end"}
    assert drawn_at(lyr, nodes_renderer(None), 200000) == {"summit", "pit", "junction", "end"}
