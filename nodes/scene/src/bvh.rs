//! A bounding-volume hierarchy over a snapshot's boxes, so a ray tests a handful of boxes
//! instead of all of them. Built per snapshot (a few hundred boxes: microseconds).
//! Written here rather than taken from a crate because the scene is only axis-aligned
//! boxes and the crates that do this (bvh, parry3d) bring a whole linear-algebra stack.

use crate::geometry::{Aabb, Ray, entered_face};
use glam::{Vec3, Vec3A};

#[derive(Debug, Clone)]
enum Node {
    Leaf { start: u32, len: u32 },
    Inner { left: u32, right: u32 },
}

/// A box in SIMD registers' layout (glam's `Vec3A`): a slab test is a few vector operations
/// instead of three of each.
#[derive(Debug, Clone, Copy)]
struct Slabs {
    min: Vec3A,
    max: Vec3A,
}

impl Slabs {
    fn of(b: &Aabb) -> Slabs {
        Slabs {
            min: b.min.into(),
            max: b.max.into(),
        }
    }

    /// Entry and exit distances of the ray's line through the box, per axis.
    fn distances(&self, origin: Vec3A, inv: Vec3A) -> (Vec3A, Vec3A) {
        let t1 = (self.min - origin) * inv;
        let t2 = (self.max - origin) * inv;
        (t1.min(t2), t1.max(t2))
    }

    /// Whether the ray passes through the box (from inside too) before `max_t`.
    fn overlaps(&self, origin: Vec3A, inv: Vec3A, max_t: f32) -> bool {
        let (near, far) = self.distances(origin, inv);
        near.max_element().max(0.0) <= far.min_element().min(max_t)
    }
}

/// A bounding-volume hierarchy over a list of boxes; [`Bvh::cast`] finds the nearest hit.
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    bounds: Vec<Slabs>,
    nodes: Vec<Node>,
    /// Box indices, grouped so that each leaf owns a contiguous run.
    order: Vec<u32>,
    /// The boxes in `order`, so that a leaf's boxes are read side by side.
    leaves: Vec<Slabs>,
}

const LEAF: usize = 4;

impl Bvh {
    /// The hierarchy over `boxes` (leaves of at most 4); [`Bvh::cast`] must be given the same
    /// slice.
    pub fn build(boxes: &[Aabb]) -> Bvh {
        let mut bvh = Bvh {
            bounds: vec![],
            nodes: vec![],
            order: (0..boxes.len() as u32).collect(),
            leaves: vec![],
        };
        if !boxes.is_empty() {
            bvh.split(boxes, 0, boxes.len());
        }
        bvh.leaves = bvh
            .order
            .iter()
            .map(|&i| Slabs::of(&boxes[i as usize]))
            .collect();
        bvh
    }

    fn split(&mut self, boxes: &[Aabb], start: usize, end: usize) -> u32 {
        let items = &mut self.order[start..end];
        let bound = items.iter().fold(boxes[items[0] as usize], |b, &i| {
            union(b, boxes[i as usize])
        });
        let id = self.nodes.len() as u32;
        self.bounds.push(Slabs::of(&bound));
        if end - start <= LEAF {
            self.nodes.push(Node::Leaf {
                start: start as u32,
                len: (end - start) as u32,
            });
            return id;
        }
        // Median split along the longest axis of the centres.
        let extent = bound.max - bound.min;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        items.sort_by(|&a, &b| {
            boxes[a as usize].center()[axis].total_cmp(&boxes[b as usize].center()[axis])
        });
        let mid = start + (end - start) / 2;
        self.nodes.push(Node::Leaf { start: 0, len: 0 }); // placeholder, replaced below
        let left = self.split(boxes, start, mid);
        let right = self.split(boxes, mid, end);
        self.nodes[id as usize] = Node::Inner { left, right };
        id
    }

    /// Nearest hit within `max_t`: (distance, normal, box index), for the boxes the
    /// hierarchy was built over. Rays starting inside a box do not hit it (the rig never
    /// stands inside geometry), as [`Aabb::intersect`].
    pub fn cast(&self, ray: &Ray, max_t: f32) -> Option<(f32, Vec3, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let (origin, inv) = (Vec3A::from(ray.origin), Vec3A::from(ray.inv()));
        // The nearest entry so far, as a position in `leaves`; its normal is found once.
        let mut best = None;
        let mut limit = max_t;
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let n = stack[top] as usize;
            if !self.bounds[n].overlaps(origin, inv, limit) {
                continue;
            }
            match self.nodes[n] {
                Node::Leaf { start, len } => {
                    for k in start as usize..(start + len) as usize {
                        let (near, far) = self.leaves[k].distances(origin, inv);
                        let enter = near.max_element();
                        if enter <= far.min_element() && enter > 1e-4 && enter < limit {
                            limit = enter;
                            best = Some(k);
                        }
                    }
                }
                Node::Inner { left, right } => {
                    stack[top] = left;
                    stack[top + 1] = right;
                    top += 2;
                }
            }
        }
        let k = best?;
        let (near, _) = self.leaves[k].distances(origin, inv);
        let normal = entered_face(near.into(), limit, ray.dir);
        Some((limit, normal, self.order[k]))
    }
}

fn union(a: Aabb, b: Aabb) -> Aabb {
    Aabb {
        min: a.min.min(b.min),
        max: a.max.max(b.max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_finds_the_same_nearest_hit_as_brute_force() {
        let boxes: Vec<Aabb> = (0..200)
            .map(|i| {
                let f = i as f32;
                let c = Vec3::new(
                    (f * 1.7).sin() * 8.0,
                    (f * 2.3).cos() * 8.0,
                    (f * 0.7).sin() * 2.0,
                );
                Aabb::new(c, c + Vec3::new(0.3 + (f * 0.1).sin().abs(), 0.4, 0.5))
            })
            .collect();
        let bvh = Bvh::build(&boxes);
        for k in 0..500 {
            let a = k as f32 * 0.0123;
            let ray = Ray::new(
                Vec3::ZERO,
                Vec3::new(a.cos(), a.sin(), (a * 3.0).sin() * 0.3),
            );
            let brute = boxes
                .iter()
                .enumerate()
                .filter_map(|(i, b)| b.intersect(&ray, 100.0).map(|(t, n)| (t, n, i as u32)))
                .min_by(|x, y| x.0.total_cmp(&y.0));
            let fast = bvh.cast(&ray, 100.0);
            assert_eq!(brute, fast, "ray {k}");
        }
    }
}
