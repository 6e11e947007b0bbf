"""The result pictures draw what their titles say: the skeleton picture's 3D panel shows the
structure lines (valleys blue, ridges brown) when the file has them and the kept skeleton by
landform when it has none; pixels counted against the drawing colours."""
import matplotlib.image as mpimg
import numpy as np
import pytest

from terrain_skeleton.core.cli.skeleton import main as skeleton_main
from terrain_skeleton.core.pictures import skeleton, structure

from paths import DEMO


def _share_near(png, colour, half="right", tol=0.08):
    """Share of the pixels of one half of ``png`` within ``tol`` (RGB, 0..1) of ``colour``."""
    img = mpimg.imread(png)[..., :3]
    w = img.shape[1] // 2
    part = img[:, w:] if half == "right" else img[:, :w]
    rgb = np.array([int(colour[k:k + 2], 16) / 255 for k in (1, 3, 5)])
    return float((np.abs(part - rgb).max(axis=-1) < tol).mean())


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("pictures")
    made = {}
    for name, extra in (("lines", []), ("plain", ["--no-structure-lines"])):
        gpkg = str(out / f"{name}.gpkg")
        assert skeleton_main([DEMO, "--elevation-field", "elev", "-o", gpkg, "--quiet", *extra]) == 0
        made[name] = gpkg
    return out, made


def test_3d_panel_draws_structure_lines_when_the_file_has_them(results):
    out, made = results
    png = {}
    for name, gpkg in made.items():
        png[name] = str(out / f"{name}.png")
        skeleton.render(gpkg, png[name])
    brown = structure.STYLE["ridges"][0]
    red = skeleton.LANDFORM_COLOURS["ridge"]           # also the summits' markers
    # with structure lines: the ridges in brown, the per-level ridges not drawn
    assert _share_near(png["lines"], brown) > 1e-4
    assert _share_near(png["plain"], brown) == 0.0
    # without them: the kept skeleton's ridges in red, far more red than the summits alone
    assert _share_near(png["plain"], red) > 3 * _share_near(png["lines"], red)
    # the valleys are blue in both
    for name in made:
        assert _share_near(png[name], skeleton.LANDFORM_COLOURS["valley"], tol=0.06) > 3e-4
