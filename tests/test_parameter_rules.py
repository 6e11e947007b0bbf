"""One rule per run parameter, in the core, and each door's words for the parameter (SPEC §13):
the Python API names it by its keyword, the command line by its flag (QGIS by its label and
key: tests/qgis/test_qgis_parameters.py)."""
import pytest

from terrain_skeleton.core.cli.args import Parser, add_quiet_argument, run_door
from terrain_skeleton.core.dem.run import DemParams
from terrain_skeleton.core.generalize.params import GeneralizeParams
from terrain_skeleton.core.model import InputError, ParameterError, Params
from terrain_skeleton.core.skeleton.run import run_skeleton
from terrain_skeleton.core.structure import check_min_area


@pytest.mark.parametrize("make, parameter, says", [
    (lambda: Params(svo_mm=0), "svo_mm", "svo_mm must be a positive number, not 0"),
    (lambda: Params(outlier_sigma=-1.5), "outlier_sigma", "outlier_sigma must be a positive number, not -1.5"),
    (lambda: Params(source_scale=float("nan")), "source_scale", "source_scale must be a positive number, not nan"),
    (lambda: Params(threshold=-5), "threshold", "threshold must be a non-negative number of ground units, not -5"),
    (lambda: Params(threshold="12"), "threshold", "threshold must be a non-negative number of ground units, not '12'"),
    (lambda: GeneralizeParams(svo=-1), "svo", "svo must be a positive distance in ground units, not -1"),
    (lambda: GeneralizeParams(svo_mm=True), "svo_mm", "svo_mm must be a positive number, not True"),
    (lambda: DemParams(cap=-1), "cap", "cap must be a non-negative number, not -1"),
    (lambda: DemParams(resolution=0), "resolution", "resolution must be a positive number, not 0"),
    (lambda: check_min_area(0), "min_area", "min_area must be a positive number, not 0"),
])
def test_the_python_api_names_a_parameter_by_its_keyword(make, parameter, says):
    with pytest.raises(ParameterError) as err:
        make()
    assert err.value.parameter == parameter and str(err.value) == says
    assert isinstance(err.value, InputError)          # what every door catches as bad input


def test_a_door_words_the_parameter_where_the_message_names_it():
    exc = ParameterError("resolution", "a 0.001 cell size gives 9 x 9 cells; choose a larger {name}")
    assert str(exc) == "a 0.001 cell size gives 9 x 9 cells; choose a larger resolution"
    assert exc.worded("--resolution") == "a 0.001 cell size gives 9 x 9 cells; choose a larger --resolution"


def test_run_skeleton_refuses_a_minimum_area_before_it_reads(tmp_path):
    with pytest.raises(ParameterError, match="^min_area must be a positive number, not -1$"):
        run_skeleton(str(tmp_path / "not_there.gpkg"), Params(), str(tmp_path / "o.gpkg"), min_area=-1)


def test_the_command_line_names_the_parameter_by_its_flag(capsys):
    """A value that passes the flag's own parsing and breaks the core's rule is named by the
    flag, not by the core's name."""
    p = Parser(prog="terrain-x")
    p.add_argument("--svo-mm", type=float, default=0.6)
    p.add_argument("--outlier-sigma", type=float, default=6.0)
    add_quiet_argument(p)

    def run(args, log):
        Params(svo_mm=args.svo_mm, outlier_sigma=args.outlier_sigma)
        return 0

    assert run_door("terrain-x", p, run, ["--svo-mm", "0"]) == 2
    assert capsys.readouterr().err.strip() == "terrain-x: error: --svo-mm must be a positive number, not 0.0"
    assert run_door("terrain-x", p, run, ["--outlier-sigma", "-2"]) == 2
    assert capsys.readouterr().err.strip() == "terrain-x: error: --outlier-sigma must be a positive number, not -2.0"

    def no_flag(args, log):            # a parameter the command line has no flag for keeps its name
        Params(sphere_factor=0)

    assert run_door("terrain-x", p, no_flag, []) == 2
    assert capsys.readouterr().err.strip() == "terrain-x: error: sphere_factor must be a positive number, not 0"
