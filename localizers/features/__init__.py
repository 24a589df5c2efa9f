"""Line features of laser scans: the segment type, split & merge (thesis 3.1) and RANSAC
(thesis 4.1) extraction."""

from localizers.features.neighbours import neighbour_counts
from localizers.features.ransac import RansacParams, ransac_lines
from localizers.features.segment import (
    LineSegment,
    fit_line,
    fitted_segment,
    scan_points,
    segments_array,
)
from localizers.features.split_merge import split_and_merge, split_merge_vertices, split_vertices

__all__ = [
    "LineSegment",
    "RansacParams",
    "fit_line",
    "fitted_segment",
    "neighbour_counts",
    "ransac_lines",
    "scan_points",
    "segments_array",
    "split_and_merge",
    "split_merge_vertices",
    "split_vertices",
]
