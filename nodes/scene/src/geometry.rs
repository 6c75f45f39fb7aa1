//! Axis-aligned boxes and rays.

use glam::Vec3;

/// A ray with its direction normalised (and the reciprocal kept for slab tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start point, world coordinates, m.
    pub origin: Vec3,
    /// Unit direction.
    pub dir: Vec3,
    inv: Vec3,
}

impl Ray {
    /// A ray from `origin` towards `dir`, which is normalised here.
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        let dir = dir.normalize();
        Ray {
            origin,
            dir,
            inv: dir.recip(),
        }
    }

    /// The reciprocal of the direction, per axis (infinite along an axis it is parallel to).
    pub fn inv(&self) -> Vec3 {
        self.inv
    }

    /// The point `t` metres along the ray.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// An axis-aligned box, world coordinates, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Corner with the smallest coordinates.
    pub min: Vec3,
    /// Corner with the largest coordinates.
    pub max: Vec3,
}

/// Where a ray hit: distance along the ray, outward surface normal, object index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray to the hit, m.
    pub t: f32,
    /// Unit outward normal of the face hit.
    pub normal: Vec3,
    /// Index of the object hit, in the snapshot's `objects`.
    pub object: u32,
}

impl Aabb {
    /// The box spanned by two corners in any order.
    pub fn new(a: Vec3, b: Vec3) -> Aabb {
        Aabb {
            min: a.min(b),
            max: a.max(b),
        }
    }

    /// The box's centre.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// The box moved by `d`.
    pub fn translated(&self, d: Vec3) -> Aabb {
        Aabb {
            min: self.min + d,
            max: self.max + d,
        }
    }

    /// Distance from `p` to the box (0 inside).
    pub fn distance(&self, p: Vec3) -> f32 {
        (self.min - p).max(p - self.max).max(Vec3::ZERO).length()
    }

    /// Slab test: entry distance in (0, max_t) and the normal of the face entered.
    /// Rays starting inside a box do not hit it (the rig never stands inside geometry).
    pub fn intersect(&self, ray: &Ray, max_t: f32) -> Option<(f32, Vec3)> {
        let t1 = (self.min - ray.origin) * ray.inv;
        let t2 = (self.max - ray.origin) * ray.inv;
        let tmin = t1.min(t2);
        let tmax = t1.max(t2);
        let enter = tmin.max_element();
        let exit = tmax.min_element();
        if enter > exit || enter <= 1e-4 || enter >= max_t {
            return None;
        }
        Some((enter, entered_face(tmin, enter, ray.dir)))
    }
}

/// The outward normal of the face a ray entered a box by at distance `enter`, given the
/// slabs' entry distances `near`: the face is on the axis whose slab was entered last.
pub(crate) fn entered_face(near: Vec3, enter: f32, dir: Vec3) -> Vec3 {
    let axis = if enter == near.x {
        0
    } else if enter == near.y {
        1
    } else {
        2
    };
    let mut normal = Vec3::ZERO;
    normal[axis] = -dir[axis].signum();
    normal
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_box_face_with_outward_normal() {
        let b = Aabb::new(Vec3::new(2.0, -1.0, -1.0), Vec3::new(3.0, 1.0, 1.0));
        let (t, n) = b.intersect(&Ray::new(Vec3::ZERO, Vec3::X), 10.0).unwrap();
        assert!((t - 2.0).abs() < 1e-6);
        assert_eq!(n, Vec3::new(-1.0, 0.0, 0.0));
        assert!(b.intersect(&Ray::new(Vec3::ZERO, -Vec3::X), 10.0).is_none());
        assert!(b.intersect(&Ray::new(Vec3::ZERO, Vec3::X), 1.5).is_none());
    }

    #[test]
    fn distance_is_zero_inside() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        assert_eq!(b.distance(Vec3::splat(0.5)), 0.0);
        assert!((b.distance(Vec3::new(3.0, 0.5, 0.5)) - 2.0).abs() < 1e-6);
    }
}
