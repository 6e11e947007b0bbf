"""Structure lines: valley lines (thalwegs) and ridge lines as connected networks (SPEC §18).

    builder = StructureBuilder(min_area)
    for level in levels:            # LayerResult, ascending, with their ``surface``
        builder.add(level)
    valleys, ridges, min_area = builder.finish()

:mod:`.band` makes the nodes of each band between two levels (contour vertices, band vertices
with interpolated heights), :mod:`.flow` drains each node to its steepest lower neighbour,
:mod:`.network` accumulates areas and cuts the network into lines with Strahler orders,
:mod:`.plains` keeps lines off the flats where the contours show nothing, :mod:`.separate`
cuts the lines where two of them meet inside both, :mod:`.flowon` lets a valley's part above
such a cut flow on to the nearest valley below it reaches (a ridge's part below one, to the
nearest ridge above), :mod:`.builder` streams the levels through
them (the skeleton run,
:func:`~..skeleton.run.run_skeleton`, feeds it each level), :mod:`.process` runs it in a
process of its own.
"""
from .builder import MIN_AREA_SPACINGS, StructureBuilder, check_min_area
from .lines import StructureLines
from .network import Lines, accumulate, network_lines, strahler
from .process import StructureProcess, StructureProcessError, fresh_processes

__all__ = ["MIN_AREA_SPACINGS", "Lines", "StructureBuilder", "StructureLines", "StructureProcess",
           "StructureProcessError", "accumulate", "check_min_area", "fresh_processes", "network_lines",
           "strahler"]
