//! Back-projected depth clouds and the distances between them.

use crate::Intrinsics;
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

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

/// A cloud with its k-d tree: the ground truth's, built once per frame for every method
/// scored against it.
pub struct Cloud {
    points: Vec<[f32; 3]>,
    tree: Tree,
}

impl Cloud {
    /// The cloud of `points`.
    pub fn new(points: Vec<[f32; 3]>) -> Cloud {
        let tree = Tree::new_from_slice(&points);
        Cloud { points, tree }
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
        let (mean_sq_ab, mean_ab) = directed(other, &self.tree);
        let (mean_sq_ba, mean_ba) = directed(&self.points, &Tree::new_from_slice(other));
        CloudDistances {
            mean_sq_ab,
            mean_sq_ba,
            mean_ab,
            mean_ba,
        }
    }
}

/// (mean squared, mean) distance from each point of `from` to its nearest point in `to`.
fn directed(from: &[[f32; 3]], to: &Tree) -> (f64, f64) {
    let (mut sq, mut lin) = (0.0f64, 0.0f64);
    for p in from {
        let d = to.nearest_one::<SquaredEuclidean>(p).distance as f64;
        sq += d;
        lin += d.sqrt();
    }
    let n = from.len() as f64;
    (sq / n, lin / n)
}
