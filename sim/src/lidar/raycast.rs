//! Ray queries against the scene's visible geometry, with two interchangeable backends:
//! MuJoCo's own `mj_ray` (tests every geom per ray), and `bvh`: the static geoms in parry3d's
//! bounding-volume hierarchy (the one under rapier's query pipeline) built once, the moving bodies
//! (drone, UGV, wheels) behind one bounding sphere each and re-posed every step from MuJoCo's geom
//! poses, each primitive intersected analytically in its own frame (meshes through parry's
//! triangle mesh). `bvh` is the default: it is the faster one (docs/notes/2026-12-15-lidar-rays-the-bvh-against-mj-ray.md; parry's own
//! shape casts were measured too, at mj_ray's speed, and dropped).
use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Point3, Vector3};
use parry3d::bounding_volume::Aabb;
use parry3d::math::Vector;
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query::Ray;
use parry3d::shape::SharedShape;

use crate::world::World;

#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum RayBackend {
    Bvh,
    Mujoco,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub distance_m: f64,
    pub geom: usize,
    /// World-frame surface normal.
    pub normal: Vector3<f64>,
}

/// Primitives in MuJoCo's conventions: centred on the geom frame, axes along its z.
enum Shape {
    Sphere(f64),
    /// Semi-axes along the geom's x, y, z.
    Ellipsoid(Vector3<f64>),
    Box(Vector3<f64>),
    /// Radius and half length.
    Capsule(f64, f64),
    Cylinder(f64, f64),
    /// Half sizes in x, y (0: unbounded); the normal is the geom's z.
    Plane(f64, f64),
    Mesh(SharedShape),
}

struct Part {
    geom: usize,
    shape: Shape,
    /// Bounding-sphere radius about the geom's origin (MuJoCo's geom_rbound).
    rbound: f64,
    /// Geom to world, refreshed each step for moving bodies.
    pos: Vector3<f64>,
    rot: Matrix3<f64>,
}

/// A moving body: its parts and a bounding sphere around them.
struct Moving {
    body: usize,
    parts: Vec<usize>,
    center: Vector3<f64>,
    radius: f64,
}

pub struct RayScene {
    backend: RayBackend,
    geomgroup: [u8; 6],
    exclude_body: usize,
    reflectivity: Vec<f64>,
    opacity: Vec<f64>,
    parts: Vec<Part>,
    statics: Vec<usize>,
    static_bvh: Bvh,
    planes: Vec<usize>,
    moving: Vec<Moving>,
}

type Best = Option<(usize, f64, Vector3<f64>)>;

fn parry_ray(o: &Vector3<f64>, d: &Vector3<f64>) -> Ray {
    Ray::new(
        Vector::new(o.x as f32, o.y as f32, o.z as f32),
        Vector::new(d.x as f32, d.y as f32, d.z as f32),
    )
}

/// Whether a ray from `o` along unit `d` can meet the sphere (center, radius).
fn may_hit_sphere(o: &Vector3<f64>, d: &Vector3<f64>, center: &Vector3<f64>, radius: f64) -> bool {
    let oc = o - center;
    let b = oc.dot(d);
    let c = oc.dot(&oc) - radius * radius;
    c <= 0.0 || (b <= 0.0 && b * b >= c)
}

/// Smallest t ≥ 0 with |o + t d| = 1 (the exit when starting inside).
fn ray_unit_sphere(o: &Vector3<f64>, d: &Vector3<f64>) -> Option<f64> {
    let (a, b, c) = (d.dot(d), o.dot(d), o.dot(o) - 1.0);
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let (t0, t1) = ((-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a);
    if t0 >= 0.0 {
        Some(t0)
    } else if t1 >= 0.0 {
        Some(t1)
    } else {
        None
    }
}

fn ray_sphere(o: &Vector3<f64>, d: &Vector3<f64>, r: f64) -> Option<f64> {
    ray_unit_sphere(&(o / r), &(d / r))
}

fn ray_box(o: &Vector3<f64>, d: &Vector3<f64>, h: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
    let (mut t_near, mut t_far, mut axis) = (f64::MIN, f64::MAX, 0);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if o[k].abs() > h[k] {
                return None;
            }
            continue;
        }
        let (mut t0, mut t1) = ((-h[k] - o[k]) / d[k], (h[k] - o[k]) / d[k]);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        if t0 > t_near {
            (t_near, axis) = (t0, k);
        }
        t_far = t_far.min(t1);
        if t_near > t_far {
            return None;
        }
    }
    if t_near < 0.0 {
        return None; // behind, or from inside (a sensor never sits inside a box)
    }
    let mut n = Vector3::zeros();
    n[axis] = -d[axis].signum();
    Some((t_near, n))
}

/// The side of the cylinder x² + y² = r², |z| ≤ h, seen from outside it.
fn ray_tube(o: &Vector3<f64>, d: &Vector3<f64>, r: f64, h: f64) -> Option<(f64, Vector3<f64>)> {
    let a = d.x * d.x + d.y * d.y;
    let c = o.x * o.x + o.y * o.y - r * r;
    if a < 1e-18 || c < 0.0 {
        return None;
    }
    let b = o.x * d.x + o.y * d.y;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / a;
    let p = o + d * t;
    (t >= 0.0 && p.z.abs() <= h).then(|| (t, Vector3::new(p.x, p.y, 0.0)))
}

fn ray_cylinder(o: &Vector3<f64>, d: &Vector3<f64>, r: f64, h: f64) -> Option<(f64, Vector3<f64>)> {
    let mut best = ray_tube(o, d, r, h);
    if d.z.abs() > 1e-15 {
        for side in [-1.0, 1.0] {
            let t = (side * h - o.z) / d.z;
            let p = o + d * t;
            if t >= 0.0
                && o.z * side > h
                && p.x * p.x + p.y * p.y <= r * r
                && best.is_none_or(|(b, _)| t < b)
            {
                best = Some((t, Vector3::new(0.0, 0.0, side)));
            }
        }
    }
    best
}

fn ray_capsule(o: &Vector3<f64>, d: &Vector3<f64>, r: f64, h: f64) -> Option<(f64, Vector3<f64>)> {
    let mut best = ray_tube(o, d, r, h);
    for side in [-1.0, 1.0] {
        let c = Vector3::new(0.0, 0.0, side * h);
        if let Some(t) = ray_sphere(&(o - c), d, r)
            && best.is_none_or(|(b, _)| t < b)
        {
            best = Some((t, o + d * t - c));
        }
    }
    best
}

impl RayScene {
    pub fn new(world: &World, backend: RayBackend) -> Self {
        let m = world.model();
        let ngeom = m.ffi().ngeom as usize;
        let reflectivity = (0..ngeom).map(|g| world.geom_reflectivity(g)).collect();
        // A translucent geom (the propeller discs) is a partial surface: its alpha is the share
        // of the beam it returns.
        let opacity = (0..ngeom).map(|g| world.geom_color(g)[3] as f64).collect();
        let exclude_body = world.sensor_head_body();
        let mut parts = Vec::new();
        for g in world.sensed_geoms() {
            let s = m.geom_size()[g];
            let shape = match m.geom_type()[g] {
                MjtGeomBase::mjGEOM_PLANE => Shape::Plane(s[0], s[1]),
                MjtGeomBase::mjGEOM_SPHERE => Shape::Sphere(s[0]),
                MjtGeomBase::mjGEOM_CAPSULE => Shape::Capsule(s[0], s[1]),
                MjtGeomBase::mjGEOM_ELLIPSOID => Shape::Ellipsoid(Vector3::new(s[0], s[1], s[2])),
                MjtGeomBase::mjGEOM_CYLINDER => Shape::Cylinder(s[0], s[1]),
                MjtGeomBase::mjGEOM_BOX => Shape::Box(Vector3::new(s[0], s[1], s[2])),
                MjtGeomBase::mjGEOM_MESH => {
                    let mesh = m.geom_dataid()[g] as usize;
                    let (va, vn) =
                        (m.mesh_vertadr()[mesh] as usize, m.mesh_vertnum()[mesh] as usize);
                    let (fa, fnum) =
                        (m.mesh_faceadr()[mesh] as usize, m.mesh_facenum()[mesh] as usize);
                    let verts = m.mesh_vert()[va..va + vn]
                        .iter()
                        .map(|v| Vector::new(v[0], v[1], v[2]))
                        .collect();
                    let faces = m.mesh_face()[fa..fa + fnum]
                        .iter()
                        .map(|f| [f[0] as u32, f[1] as u32, f[2] as u32])
                        .collect();
                    match SharedShape::trimesh(verts, faces) {
                        Ok(t) => Shape::Mesh(t),
                        Err(_) => continue, // a degenerate mesh has no surface to hit
                    }
                }
                _ => continue, // height fields and SDFs are not used by the scenes
            };
            let (pos, rot) = world.geom_pose(g);
            parts.push(Part { geom: g, shape, rbound: m.geom_rbound()[g], pos, rot });
        }
        // Static: welded to the world and not mocap; planes are tested on their own.
        let is_static = |g: usize| {
            let b = m.geom_bodyid()[g] as usize;
            m.body_weldid()[b] == 0 && m.body_mocapid()[m.body_rootid()[b] as usize] < 0
        };
        let planes: Vec<usize> =
            (0..parts.len()).filter(|&i| matches!(parts[i].shape, Shape::Plane(..))).collect();
        let statics: Vec<usize> = (0..parts.len())
            .filter(|&i| is_static(parts[i].geom) && !planes.contains(&i))
            .collect();
        let mut moving: Vec<Moving> = Vec::new();
        for i in (0..parts.len()).filter(|&i| !is_static(parts[i].geom) && !planes.contains(&i)) {
            let body = m.geom_bodyid()[parts[i].geom] as usize;
            match moving.iter_mut().find(|mv| mv.body == body) {
                Some(mv) => mv.parts.push(i),
                None => moving.push(Moving {
                    body,
                    parts: vec![i],
                    center: Vector3::zeros(),
                    radius: 0.0,
                }),
            }
        }
        let aabbs: Vec<Aabb> = statics.iter().map(|&i| Self::aabb(&parts[i])).collect();
        let static_bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
        let geomgroup = [1, 1, 1, 0, 0, 0];
        let mut scene = RayScene {
            backend,
            geomgroup,
            exclude_body,
            reflectivity,
            opacity,
            parts,
            statics,
            static_bvh,
            planes,
            moving,
        };
        scene.update(world);
        scene
    }

    /// World bounding box of a part: |R| times its local half extents.
    fn aabb(part: &Part) -> Aabb {
        let (center, half) = match &part.shape {
            Shape::Sphere(r) => (Vector3::zeros(), Vector3::repeat(*r)),
            Shape::Ellipsoid(r) | Shape::Box(r) => (Vector3::zeros(), *r),
            Shape::Capsule(r, h) => (Vector3::zeros(), Vector3::new(*r, *r, h + r)),
            Shape::Cylinder(r, h) => (Vector3::zeros(), Vector3::new(*r, *r, *h)),
            Shape::Mesh(mesh) => {
                let a = mesh.compute_local_aabb();
                let (lo, hi) = (
                    Vector3::new(a.mins.x, a.mins.y, a.mins.z),
                    Vector3::new(a.maxs.x, a.maxs.y, a.maxs.z),
                );
                ((lo + hi).cast::<f64>() / 2.0, (hi - lo).cast::<f64>() / 2.0)
            }
            Shape::Plane(..) => unreachable!("planes are not in the hierarchy"),
        };
        let (c, e) = (part.pos + part.rot * center, part.rot.abs() * half);
        let (lo, hi) = ((c - e).cast::<f32>(), (c + e).cast::<f32>());
        Aabb::new(Vector::new(lo.x, lo.y, lo.z), Vector::new(hi.x, hi.y, hi.z))
    }

    pub fn backend(&self) -> RayBackend {
        self.backend
    }

    /// Re-poses the moving bodies from MuJoCo's current geom poses.
    pub fn update(&mut self, world: &World) {
        let m = world.model();
        for mv in &mut self.moving {
            let mut lo = Vector3::repeat(f64::MAX);
            let mut hi = Vector3::repeat(f64::MIN);
            for &i in &mv.parts {
                let g = self.parts[i].geom;
                let (p, r) = world.geom_pose(g);
                (self.parts[i].pos, self.parts[i].rot) = (p, r);
                let rb = m.geom_rbound()[g];
                lo = lo.inf(&(p - Vector3::repeat(rb)));
                hi = hi.sup(&(p + Vector3::repeat(rb)));
            }
            mv.center = (lo + hi) / 2.0;
            mv.radius = (hi - lo).norm() / 2.0;
        }
    }

    /// Distance along the ray to part i and the hit normal in the part's frame.
    fn cast_part(
        &self,
        i: usize,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_m: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let part = &self.parts[i];
        let o = part.rot.tr_mul(&(origin.coords - part.pos));
        let d = part.rot.tr_mul(dir);
        let hit = match &part.shape {
            Shape::Sphere(r) => ray_sphere(&o, &d, *r).map(|t| (t, o + d * t)),
            Shape::Ellipsoid(r) => ray_unit_sphere(&o.component_div(r), &d.component_div(r))
                .map(|t| (t, (o + d * t).component_div(&r.component_mul(r)))),
            Shape::Box(h) => ray_box(&o, &d, h),
            Shape::Cylinder(r, h) => ray_cylinder(&o, &d, *r, *h),
            Shape::Capsule(r, h) => ray_capsule(&o, &d, *r, *h),
            Shape::Plane(hx, hy) => {
                if d.z.abs() < 1e-12 || o.z * d.z >= 0.0 {
                    return None; // parallel, or moving away from the plane
                }
                let t = -o.z / d.z;
                let p = o + d * t;
                ((*hx <= 0.0 || p.x.abs() <= *hx) && (*hy <= 0.0 || p.y.abs() <= *hy))
                    .then_some((t, Vector3::z()))
            }
            Shape::Mesh(mesh) => mesh
                .cast_local_ray_and_get_normal(&parry_ray(&o, &d), max_m as f32, true)
                .map(|h| {
                    (
                        h.time_of_impact as f64,
                        Vector3::new(h.normal.x, h.normal.y, h.normal.z).cast::<f64>(),
                    )
                }),
        }?;
        (hit.0 >= 0.0 && hit.0 <= max_m).then_some(hit)
    }

    /// Nearest hit along `dir` (unit) from `origin` within `max_m`. Reads the world only, so it
    /// can run on many threads at once.
    pub fn cast(
        &self,
        world: &World,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_m: f64,
    ) -> Option<Hit> {
        match self.backend {
            RayBackend::Mujoco => self.cast_mujoco(world, origin, dir, max_m),
            RayBackend::Bvh => self.cast_bvh(origin, dir, max_m),
        }
    }

    fn cast_bvh(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64) -> Option<Hit> {
        let mut best: Best = None;
        let consider = |best: &mut Best, i: usize, hit: Option<(f64, Vector3<f64>)>| {
            if let Some((t, n)) = hit
                && best.is_none_or(|(_, b, _)| t < b)
            {
                *best = Some((i, t, n));
            }
        };
        let limit = |best: &Best| best.map_or(max_m, |(_, t, _)| t);
        for &i in &self.planes {
            consider(&mut best, i, self.cast_part(i, origin, dir, max_m));
        }
        let lim = limit(&best);
        let ray = parry_ray(&origin.coords, dir);
        if let Some((leaf, _)) = self.static_bvh.cast_ray(&ray, lim as f32, |leaf, l| {
            self.cast_part(self.statics[leaf as usize], origin, dir, (l as f64).min(lim))
                .map(|(t, _)| t as f32)
        }) {
            let i = self.statics[leaf as usize];
            consider(&mut best, i, self.cast_part(i, origin, dir, lim));
        }
        for mv in &self.moving {
            // The body's bounding sphere, then each geom's (the sensor sits inside its own UGV's).
            if !may_hit_sphere(&origin.coords, dir, &mv.center, mv.radius) {
                continue;
            }
            for &i in &mv.parts {
                if may_hit_sphere(&origin.coords, dir, &self.parts[i].pos, self.parts[i].rbound) {
                    let l = limit(&best);
                    consider(&mut best, i, self.cast_part(i, origin, dir, l));
                }
            }
        }
        best.map(|(i, t, n)| {
            let n = (self.parts[i].rot * n).try_normalize(1e-12).unwrap_or(-dir);
            Hit { distance_m: t, geom: self.parts[i].geom, normal: n }
        })
    }

    fn cast_mujoco(
        &self,
        world: &World,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_m: f64,
    ) -> Option<Hit> {
        let (pnt, vec) = ([origin.x, origin.y, origin.z], [dir.x, dir.y, dir.z]);
        let (d, geom, normal) = world.ray(pnt, vec, &self.geomgroup, Some(self.exclude_body))?;
        (d <= max_m).then(|| Hit { distance_m: d, geom, normal: Vector3::from(normal) })
    }

    /// The geom's NIR reflectivity (`World::geom_reflectivity`).
    pub fn reflectivity(&self, geom: usize) -> f64 {
        self.reflectivity[geom]
    }

    /// The share of a beam the geom stops: 1 but for translucent parts.
    pub fn opacity(&self, geom: usize) -> f64 {
        self.opacity[geom]
    }
}
