"""Nearest obstacle per image column, from GRADE's refined depth.

Input `depth`: metric depth, f32 [H, W] in metres (REP 118; NaN or 0 where unknown), such
as `diffusion/depth`. Output `nearest`: f32 [W], per image column the distance to the
nearest obstacle in metres, +inf where the column holds none within `max_range_m`
(REP 117's "no return").

The floor and the ceiling are near but not obstacles: only the rows of the band
`rows` (fractions of the image height, top to bottom) are searched. A single speckle must
not stop a robot, so a column's distance is a low quantile (`quantile`) of its depths,
not their minimum.
"""

import numpy as np

import gradeflow as gf

contract = (
    gf.Contract("nearest_obstacle", "nearest obstacle distance per image column, from metric depth")
    .param(gf.Param.array("rows", default=[0.3, 0.7], min=0.0, max=1.0,
                          help="the band of rows searched, as fractions of the height (top, bottom)"))
    .param(gf.Param.float("quantile", default=0.05, min=0.0, max=1.0,
                          help="the quantile of a column's depths taken as its distance"))
    .param(gf.Param.float("min_range_m", default=0.2, min=0.0, help="nearer depths are not returns"))
    .param(gf.Param.float("max_range_m", default=10.0, above=0.0, help="farther columns report +inf"))
    .input(gf.Port("depth", dtype="f32", shape=["H", "W"]))
    .output(gf.Port("nearest", dtype="f32", shape=["W"]))
)


def nearest_per_column(depth, rows, quantile, min_range, max_range):
    """Per column of `depth` [H, W], the `quantile` of its valid depths in the band `rows`."""
    h = depth.shape[0]
    top = int(round(rows[0] * h))
    bottom = max(int(round(rows[1] * h)), top + 1)
    band = depth[top:bottom]
    valid = np.isfinite(band) & (band >= min_range) & (band <= max_range)
    # Invalid depths sort last as +inf; a column's quantile is its k-th smallest valid one
    # (the lower quantile: no interpolation), and +inf in a column with none.
    d = np.sort(np.where(valid, band, np.inf), axis=0)
    n = valid.sum(axis=0)
    k = np.floor(quantile * np.maximum(n - 1, 0)).astype(np.intp)
    return d[k, np.arange(d.shape[1])].astype(np.float32, copy=False)


def body(node):
    rows = node.param("rows")
    if len(rows) != 2 or not rows[0] < rows[1]:
        raise gf.ConfigurationError(f'param "rows": (top, bottom) with top < bottom, got {rows}')
    quantile = node.param("quantile")
    min_range, max_range = node.param("min_range_m"), node.param("max_range_m")
    out = node.output("nearest")
    for s in node.inputs():
        depth = s["depth"]  # a read-only view of the shared-memory sample
        with out.loan(s.meta, [depth.shape[1]]) as nearest:
            nearest[:] = nearest_per_column(depth, rows, quantile, min_range, max_range)


if __name__ == "__main__":
    gf.run(contract, body)
