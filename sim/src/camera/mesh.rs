//! Triangle meshes of MuJoCo geoms in their own frames (MuJoCo's size conventions: radii and
//! half lengths, axes along z), with normals and texture coordinates.
use bytemuck::{Pod, Zeroable};
use mujoco_rs::prelude::*;

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
}

#[derive(Default)]
pub struct Mesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

/// Segments around a round part of radius r: chords of at most 5 mm, 8 to 24 of them. A 4 mm
/// leg needs no 24 (on a CPU rasteriser every triangle costs, however few pixels it covers).
fn segments(r: f64) -> usize {
    ((std::f64::consts::TAU * r / 0.005).ceil() as usize).clamp(8, 24)
}

impl Mesh {
    fn vertex(&mut self, pos: [f64; 3], normal: [f64; 3], uv: [f64; 2]) -> u32 {
        self.vertices.push(Vertex {
            pos: pos.map(|x| x as f32),
            normal: normal.map(|x| x as f32),
            uv: uv.map(|x| x as f32),
        });
        (self.vertices.len() - 1) as u32
    }

    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.indices.extend_from_slice(&[a, b, c, a, c, d]);
    }

    /// A grid of (rows+1)×(cols+1) vertices from `f(i/rows, j/cols)`, stitched into quads.
    fn grid(&mut self, rows: usize, cols: usize, f: impl Fn(f64, f64) -> ([f64; 3], [f64; 3])) {
        let base = self.vertices.len() as u32;
        for i in 0..=rows {
            for j in 0..=cols {
                let (u, v) = (i as f64 / rows as f64, j as f64 / cols as f64);
                let (p, n) = f(u, v);
                self.vertex(p, n, [v, u]);
            }
        }
        let w = (cols + 1) as u32;
        for i in 0..rows as u32 {
            for j in 0..cols as u32 {
                let a = base + i * w + j;
                self.quad(a, a + 1, a + w + 1, a + w);
            }
        }
    }

    /// An ellipsoid with semi-axes r (a sphere when equal), centred at z = dz, rows over
    /// polar angle [θ0, θ1].
    fn ellipsoid_band(&mut self, r: [f64; 3], dz: f64, th0: f64, th1: f64) {
        let n = segments(r[0].max(r[1]).max(r[2]));
        self.grid(n / 2, n, |u, v| {
            let th = th0 + (th1 - th0) * u;
            let ph = v * std::f64::consts::TAU;
            let (x, y, z) = (th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let n = [x / r[0], y / r[1], z / r[2]];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            ([x * r[0], y * r[1], z * r[2] + dz], [n[0] / l, n[1] / l, n[2] / l])
        });
    }

    fn tube(&mut self, r: f64, h: f64) {
        self.grid(1, segments(r), |u, v| {
            let ph = v * std::f64::consts::TAU;
            let (c, s) = (ph.cos(), ph.sin());
            ([r * c, r * s, h - 2.0 * h * u], [c, s, 0.0])
        });
    }

    fn disc(&mut self, r: f64, z: f64, up: f64) {
        let centre = self.vertex([0.0, 0.0, z], [0.0, 0.0, up], [0.5, 0.5]);
        let base = self.vertices.len() as u32;
        let n = segments(r);
        for k in 0..=n {
            let ph = k as f64 / n as f64 * std::f64::consts::TAU;
            self.vertex(
                [r * ph.cos(), r * ph.sin(), z],
                [0.0, 0.0, up],
                [0.5 + 0.5 * ph.cos(), 0.5 + 0.5 * ph.sin()],
            );
        }
        for k in 0..n as u32 {
            self.indices.extend_from_slice(&[centre, base + k, base + k + 1]);
        }
    }

    fn boxed(&mut self, h: [f64; 3]) {
        // Each face: normal axis, sign; the other two axes span it.
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
                self.grid(1, 1, |u, v| {
                    let mut p = [0.0; 3];
                    let mut n = [0.0; 3];
                    p[axis] = sign * h[axis];
                    n[axis] = sign;
                    p[a] = (2.0 * u - 1.0) * h[a] * sign;
                    p[b] = (2.0 * v - 1.0) * h[b];
                    (p, n)
                });
            }
        }
    }

    /// The mesh of geom `g` of `model`, or None for types the scenes do not use.
    pub fn of_geom(model: &MjModel, g: usize) -> Option<Mesh> {
        let s = model.geom_size()[g];
        let mut m = Mesh::default();
        let pi = std::f64::consts::PI;
        match model.geom_type()[g] {
            MjtGeomBase::mjGEOM_PLANE => {
                // An unbounded plane (size 0) is drawn 500 m wide.
                let (hx, hy) =
                    (if s[0] > 0.0 { s[0] } else { 250.0 }, if s[1] > 0.0 { s[1] } else { 250.0 });
                let base = m.vertices.len() as u32;
                for (x, y) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    m.vertex(
                        [x * hx, y * hy, 0.0],
                        [0.0, 0.0, 1.0],
                        [(x + 1.0) / 2.0, (y + 1.0) / 2.0],
                    );
                }
                m.quad(base, base + 1, base + 2, base + 3);
            }
            MjtGeomBase::mjGEOM_SPHERE => m.ellipsoid_band([s[0]; 3], 0.0, 0.0, pi),
            MjtGeomBase::mjGEOM_ELLIPSOID => m.ellipsoid_band([s[0], s[1], s[2]], 0.0, 0.0, pi),
            MjtGeomBase::mjGEOM_CAPSULE => {
                m.ellipsoid_band([s[0]; 3], s[1], 0.0, pi / 2.0);
                m.tube(s[0], s[1]);
                m.ellipsoid_band([s[0]; 3], -s[1], pi / 2.0, pi);
            }
            MjtGeomBase::mjGEOM_CYLINDER => {
                m.tube(s[0], s[1]);
                m.disc(s[0], s[1], 1.0);
                m.disc(s[0], -s[1], -1.0);
            }
            MjtGeomBase::mjGEOM_BOX => m.boxed([s[0], s[1], s[2]]),
            MjtGeomBase::mjGEOM_MESH => {
                let id = model.geom_dataid()[g] as usize;
                let (va, fa, fnum) = (
                    model.mesh_vertadr()[id] as usize,
                    model.mesh_faceadr()[id] as usize,
                    model.mesh_facenum()[id] as usize,
                );
                let vert = &model.mesh_vert()[va..];
                for f in &model.mesh_face()[fa..fa + fnum] {
                    let p: Vec<[f64; 3]> =
                        f.iter().map(|&i| vert[i as usize].map(|x| x as f64)).collect();
                    let (e1, e2) = (
                        [p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]],
                        [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]],
                    );
                    let n = [
                        e1[1] * e2[2] - e1[2] * e2[1],
                        e1[2] * e2[0] - e1[0] * e2[2],
                        e1[0] * e2[1] - e1[1] * e2[0],
                    ];
                    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
                    let n = n.map(|x| x / l);
                    let ids: Vec<u32> = p.iter().map(|q| m.vertex(*q, n, [q[0], q[1]])).collect();
                    m.indices.extend_from_slice(&ids);
                }
            }
            _ => return None,
        }
        Some(m)
    }
}
