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
    /// Both clouds must be non-empty.
    pub fn between(a: &[[f32; 3]], b: &[[f32; 3]]) -> CloudDistances {
        assert!(!a.is_empty() && !b.is_empty(), "clouds must not be empty");
        let (mean_sq_ab, mean_ab) = directed(a, b);
        let (mean_sq_ba, mean_ba) = directed(b, a);
        CloudDistances {
            mean_sq_ab,
            mean_sq_ba,
            mean_ab,
            mean_ba,
        }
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

/// (mean squared, mean) distance from each point of `from` to its nearest point of `to`.
fn directed(from: &[[f32; 3]], to: &[[f32; 3]]) -> (f64, f64) {
    // Small leaves: back-projected clouds are dense surfaces, where a query's ball meets
    // many leaves, and scanning short ones is cheaper (measured with callgrind: 8 < 32 < 64).
    let tree: ImmutableKdTree<f32, u32, 3, 8> = ImmutableKdTree::new_from_slice(to);
    let (mut sq, mut lin) = (0.0f64, 0.0f64);
    for p in from {
        let d = tree.nearest_one::<SquaredEuclidean>(p).distance as f64;
        sq += d;
        lin += d.sqrt();
    }
    let n = from.len() as f64;
    (sq / n, lin / n)
}
