//! Back-projected depth clouds and the distances between them.

use crate::Intrinsics;
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::traits::DistanceMetric;

/// Points of the `valid` pixels on every `stride`-th row and column, in the camera's optical
/// frame (x right, y down, z forward, metres), through pixel centres.
pub fn back_project(
    depth: &[f32],
    valid: &[bool],
    [h, w]: [usize; 2],
    stride: usize,
    k: Intrinsics,
) -> Vec<[f32; 3]> {
    let mut points = Vec::with_capacity(depth.len() / (stride * stride));
    for v in (0..h).step_by(stride) {
        for u in (0..w).step_by(stride) {
            let i = v * w + u;
            if valid[i] {
                let z = depth[i];
                points.push([
                    (u as f32 + 0.5 - k.cx) * z / k.fx,
                    (v as f32 + 0.5 - k.cy) * z / k.fy,
                    z,
                ]);
            }
        }
    }
    points
}

/// Mean nearest-neighbour distances in both directions between two clouds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudDistances {
    /// Mean squared distance from each point of `a` to its nearest point of `b`.
    pub mean_sq_ab: f64,
    /// Mean squared distance from each point of `b` to its nearest point of `a`.
    pub mean_sq_ba: f64,
    /// Mean (unsquared) distance from `a` to `b`.
    pub mean_ab: f64,
    /// Mean (unsquared) distance from `b` to `a`.
    pub mean_ba: f64,
}

impl CloudDistances {
    /// Between any two clouds, with k-d trees; both must be non-empty.
    pub fn between(a: &[[f32; 3]], b: &[[f32; 3]]) -> CloudDistances {
        assert!(!a.is_empty() && !b.is_empty(), "clouds must not be empty");
        Cloud::new(b.to_vec()).distances_from(a)
    }

    /// Chamfer distance (m²): the sum of the two mean squared distances.
    pub fn chamfer(&self) -> f64 {
        self.mean_sq_ab + self.mean_sq_ba
    }

    /// Modified Hausdorff distance (Dubuisson & Jain 1994, m): the larger mean distance.
    pub fn modified_hausdorff(&self) -> f64 {
        self.mean_ab.max(self.mean_ba)
    }
}

/// Small leaves: back-projected clouds are dense surfaces, where a query's ball meets many
/// leaves, and scanning short ones is cheaper (measured with callgrind: 8 < 32 < 64).
type Tree = ImmutableKdTree<f32, u32, 3, 8>;

/// A cloud with its k-d tree, and the image grid it was back-projected from: the ground
/// truth's, built once per frame for every method scored against it.
pub struct Cloud {
    points: Vec<[f32; 3]>,
    tree: Tree,
    grid: Option<Grid>,
}

impl Cloud {
    /// The cloud of `points`, from anywhere.
    pub fn new(points: Vec<[f32; 3]>) -> Cloud {
        let tree = Tree::new_from_slice(&points);
        Cloud {
            points,
            tree,
            grid: None,
        }
    }

    /// The cloud [`back_project`] gives of `depth` on the `valid` pixels, which knows the
    /// grid it came from (see [`Cloud::distances_from_same_pixels`]).
    pub fn back_projected(
        depth: &[f32],
        valid: &[bool],
        shape: [usize; 2],
        stride: usize,
        k: Intrinsics,
    ) -> Cloud {
        let points = back_project(depth, valid, shape, stride, k);
        Cloud {
            grid: Some(Grid::new(valid, shape, stride, k)),
            ..Cloud::new(points)
        }
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The distances between `other` (as `a`) and this cloud (as `b`); both non-empty.
    pub fn distances_from(&self, other: &[[f32; 3]]) -> CloudDistances {
        assert!(
            !other.is_empty() && !self.is_empty(),
            "clouds must not be empty"
        );
        let theirs = Tree::new_from_slice(other);
        let (mean_sq_ab, mean_ab) = mean_nearest(other.iter().map(|p| nearest_in(&self.tree, p)));
        let (mean_sq_ba, mean_ba) =
            mean_nearest(self.points.iter().map(|p| nearest_in(&theirs, p)));
        CloudDistances {
            mean_sq_ab,
            mean_sq_ba,
            mean_ab,
            mean_ba,
        }
    }

    /// [`distances_from`](Self::distances_from) for `other` back-projected from the same
    /// pixels as this cloud (a prediction on the ground truth's valid pixels): the same
    /// values, bit for bit, found sooner. Each point's nearest neighbour is sought outward
    /// from its own pixel, until the planes bounding the pixels searched are farther than the
    /// nearest point found; a search that would need many pixels (a prediction far off, or
    /// behind the camera) asks the k-d tree instead.
    pub fn distances_from_same_pixels(&self, other: &[[f32; 3]]) -> CloudDistances {
        let Some(grid) = self
            .grid
            .as_ref()
            .filter(|_| other.len() == self.points.len())
        else {
            return self.distances_from(other);
        };
        assert!(!other.is_empty(), "clouds must not be empty");
        let theirs = std::cell::OnceCell::new();
        let their_tree = || theirs.get_or_init(|| Tree::new_from_slice(other));
        let in_front = other.iter().all(|p| p[2] > 0.0);
        let (mean_sq_ab, mean_ab) = mean_nearest(other.iter().enumerate().map(|(i, p)| {
            grid.nearest(p, i, &self.points)
                .unwrap_or_else(|| nearest_in(&self.tree, p))
        }));
        let (mean_sq_ba, mean_ba) = mean_nearest(self.points.iter().enumerate().map(|(i, p)| {
            in_front
                .then(|| grid.nearest(p, i, other))
                .flatten()
                .unwrap_or_else(|| nearest_in(their_tree(), p))
        }));
        CloudDistances {
            mean_sq_ab,
            mean_sq_ba,
            mean_ab,
            mean_ba,
        }
    }
}

/// (mean squared, mean) distance over nearest-neighbour squared distances, summed in order.
fn mean_nearest(squared: impl Iterator<Item = f32>) -> (f64, f64) {
    let (mut sq, mut lin, mut n) = (0.0f64, 0.0f64, 0usize);
    for d in squared {
        let d = d as f64;
        sq += d;
        lin += d.sqrt();
        n += 1;
    }
    (sq / n as f64, lin / n as f64)
}

/// Squared distance from `p` to its nearest point in `tree`.
fn nearest_in(tree: &Tree, p: &[f32; 3]) -> f32 {
    tree.nearest_one::<SquaredEuclidean>(p).distance
}

/// Pixels a grid search may visit before it hands the point to the k-d tree.
const GRID_SEARCH_CELLS: usize = 192;

/// The grid a cloud was back-projected from: which point each sampled pixel gave, and the
/// planes through the camera between neighbouring columns and rows of samples.
///
/// A point at a sample left of the plane between columns c − 1 and c (x = x_c·z, through
/// the camera) lies left of it, whatever its depth (> 0): the plane sits half a sample from
/// either column's rays. So a point right of the plane is at least its distance from the
/// plane away from all of them.
struct Grid {
    rows: usize,
    cols: usize,
    /// Per sample, row-major: the index of its point, or `NONE`.
    points_of_cells: Vec<u32>,
    /// Per point: its sample.
    cells_of_points: Vec<u32>,
    /// `x_c` of the plane before column c (index c; 0 unused).
    col_planes: Vec<f64>,
    /// `y_r` of the plane before row r.
    row_planes: Vec<f64>,
    /// Angle between neighbouring samples' rays at the image centre (rad).
    sample_angle: f64,
}

const NONE: u32 = u32::MAX;

impl Grid {
    fn new(valid: &[bool], [h, w]: [usize; 2], stride: usize, k: Intrinsics) -> Grid {
        let (rows, cols) = (h.div_ceil(stride), w.div_ceil(stride));
        let mut points_of_cells = vec![NONE; rows * cols];
        let mut cells_of_points = vec![];
        for r in 0..rows {
            for c in 0..cols {
                if valid[r * stride * w + c * stride] {
                    points_of_cells[r * cols + c] = cells_of_points.len() as u32;
                    cells_of_points.push((r * cols + c) as u32);
                }
            }
        }
        // Halfway between the pixel centres of samples n − 1 and n, in normalised coordinates.
        let planes = |n: usize, centre: f32, focal: f32| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let between = (i * stride) as f64 - stride as f64 / 2.0 + 0.5;
                    (between - centre as f64) / focal as f64
                })
                .collect()
        };
        Grid {
            rows,
            cols,
            points_of_cells,
            cells_of_points,
            col_planes: planes(cols, k.cx, k.fx),
            row_planes: planes(rows, k.cy, k.fy),
            sample_angle: stride as f64 / k.fx.max(k.fy) as f64,
        }
    }

    /// The squared distance from `p`, a point at the sample of point `i`, to its nearest
    /// point in `target` (a cloud on this grid, every point in front of the camera), as the
    /// k-d tree computes it; `None` where that takes more than [`GRID_SEARCH_CELLS`].
    fn nearest(&self, p: &[f32; 3], i: usize, target: &[[f32; 3]]) -> Option<f32> {
        let cell = self.cells_of_points[i] as usize;
        let (row, col) = (cell / self.cols, cell % self.cols);
        // The window searched, inclusive.
        let (mut r0, mut r1, mut c0, mut c1) = (row, row, col, col);
        let mut best = f32::INFINITY;
        let mut searched = 0;
        let search = |r: usize, c: usize, best: &mut f32| {
            let j = self.points_of_cells[r * self.cols + c];
            if j != NONE {
                *best = best.min(SquaredEuclidean::dist(&target[j as usize], p));
            }
        };
        search(row, col, &mut best);
        let [x, y, z] = p.map(f64::from);
        // The nearest point is at most `best` away: the window it needs is about that over
        // the samples' spacing at p's depth. Too wide, and the tree is faster.
        let reach = (best as f64).sqrt() / (z.abs() * self.sample_angle);
        if (2.0 * reach + 1.0).powi(2) > GRID_SEARCH_CELLS as f64 {
            return None;
        }
        // How far `p` is beyond (on the window's side of) the plane `side` through the camera.
        let beyond = |side: f64, plane: f64| side.max(0.0) / (1.0 + plane * plane).sqrt();
        loop {
            let lower = [
                (c0 > 0).then(|| beyond(x - self.col_planes[c0] * z, self.col_planes[c0])),
                (c1 + 1 < self.cols)
                    .then(|| beyond(self.col_planes[c1 + 1] * z - x, self.col_planes[c1 + 1])),
                (r0 > 0).then(|| beyond(y - self.row_planes[r0] * z, self.row_planes[r0])),
                (r1 + 1 < self.rows)
                    .then(|| beyond(self.row_planes[r1 + 1] * z - y, self.row_planes[r1 + 1])),
            ];
            let Some((side, bound)) = lower
                .iter()
                .enumerate()
                .filter_map(|(s, b)| b.map(|b| (s, b)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
            else {
                return Some(best); // the window is the whole grid
            };
            // A margin far above f32's rounding of the distances compared.
            if bound * bound * (1.0 - 1e-5) > best as f64 {
                return Some(best);
            }
            if searched > GRID_SEARCH_CELLS {
                return None;
            }
            match side {
                0 => c0 -= 1,
                1 => c1 += 1,
                2 => r0 -= 1,
                _ => r1 += 1,
            }
            if side < 2 {
                let c = if side == 0 { c0 } else { c1 };
                (r0..=r1).for_each(|r| search(r, c, &mut best));
                searched += r1 - r0 + 1;
            } else {
                let r = if side == 2 { r0 } else { r1 };
                (c0..=c1).for_each(|c| search(r, c, &mut best));
                searched += c1 - c0 + 1;
            }
        }
    }
}
