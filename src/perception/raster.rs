//! A software rasteriser: z-buffered depth (camera-frame z, m) and diffuse-shaded colour of
//! every body in the world. Deterministic (no threads, fixed triangle order, top-left fill
//! rule) and cheap enough that rendering is never the bottleneck (see `bench perception`).

use nalgebra::{Isometry3, Point3, Vector3};
use std::sync::Arc;

use super::camera::Camera;
use crate::error::Result;
use crate::sim::mesh::Mesh;
use crate::sim::world::{TABLE_CENTRE, TABLE_HALF_EXTENTS};
use crate::sim::World;

/// Colour of the table top, RGB in [0, 1].
pub const TABLE_COLOR: [f32; 3] = [0.55, 0.55, 0.52];

/// Colour of the robot's links.
pub const ROBOT_COLOR: [f32; 3] = [0.85, 0.45, 0.1];

/// One thing to draw: a mesh at a pose with a colour.
#[derive(Clone, Debug)]
pub struct Item {
    pub mesh: Arc<Mesh>,
    /// Mesh frame → world.
    pub pose: Isometry3<f64>,
    /// RGB in [0, 1].
    pub color: [f32; 3],
}

/// What a camera sees.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdImage {
    pub width: usize,
    pub height: usize,
    /// Row-major RGB, 8 bit.
    pub rgb: Vec<[u8; 3]>,
    /// Row-major camera-frame z, m; 0 where nothing was hit.
    pub depth: Vec<f32>,
}

/// The table top (a quad at z = 0) and every live object of the world.
pub fn world_items(world: &World) -> Result<Vec<Item>> {
    let [cx, cy, _] = TABLE_CENTRE;
    let [hx, hy, _] = TABLE_HALF_EXTENTS;
    let table = Mesh {
        vertices: vec![
            [cx - hx, cy - hy, 0.0],
            [cx + hx, cy - hy, 0.0],
            [cx + hx, cy + hy, 0.0],
            [cx - hx, cy + hy, 0.0],
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    };
    let mut items = vec![Item {
        mesh: Arc::new(table),
        pose: Isometry3::identity(),
        color: TABLE_COLOR,
    }];
    for (id, o) in world.objects() {
        items.push(Item {
            mesh: o.model.render_mesh(),
            pose: world.pose(id)?,
            color: o.color,
        });
    }
    if let Some(body) = world.robot_body() {
        let body = body.clone();
        let poses = world.robot_com_poses()?;
        for (link, pose) in body.links.iter().zip(&poses) {
            for (at, shape) in &link.shapes {
                items.push(Item {
                    mesh: Arc::new(crate::sim::robot::shape_mesh(shape)),
                    pose: pose * at,
                    color: ROBOT_COLOR,
                });
            }
        }
        for (at, shape) in &body.base_shapes {
            items.push(Item {
                mesh: Arc::new(crate::sim::robot::shape_mesh(shape)),
                pose: body.base * at,
                color: ROBOT_COLOR,
            });
        }
        if let Some((half, centre)) = body.pedestal {
            let mesh = crate::sim::mesh::cuboid(2.0 * half[0], 2.0 * half[1], 2.0 * half[2]);
            items.push(Item {
                mesh: Arc::new(mesh),
                pose: Isometry3::translation(centre[0], centre[1], centre[2]),
                color: ROBOT_COLOR,
            });
        }
    }
    Ok(items)
}

/// A vertex in camera space.
#[derive(Clone, Copy)]
struct CamVertex {
    p: Vector3<f64>,
}

/// Renders the items through `camera`. Light comes along the optical axis, so shading is
/// 25 % ambient + 75 % |n · z_camera|.
pub fn render(camera: &Camera, items: &[Item]) -> RgbdImage {
    let k = camera.intrinsics;
    let (w, h) = (k.width, k.height);
    let mut depth = vec![f32::INFINITY; w * h];
    let mut rgb = vec![[0u8; 3]; w * h];
    let to_cam = camera.pose.inverse();
    let mut clipped: Vec<Vector3<f64>> = Vec::with_capacity(8);
    let mut cam: Vec<CamVertex> = Vec::new();
    for item in items {
        let t = to_cam * item.pose;
        cam.clear();
        cam.extend(item.mesh.vertices.iter().map(|v| CamVertex {
            p: (t * Point3::from(*v)).coords,
        }));
        for tri in &item.mesh.triangles {
            let a = cam[tri[0] as usize].p;
            let b = cam[tri[1] as usize].p;
            let c = cam[tri[2] as usize].p;
            let n = (b - a).cross(&(c - a));
            let len = n.norm();
            if len < 1e-18 {
                continue;
            }
            // Back-face culling: the camera is at the origin of this frame.
            if n.dot(&a) >= 0.0 {
                continue;
            }
            // Directional light along the optical axis: one shade per plane.
            let shade = 0.25 + 0.75 * (n.z.abs() / len);
            let color = [
                (item.color[0] as f64 * shade * 255.0)
                    .round()
                    .clamp(0.0, 255.0) as u8,
                (item.color[1] as f64 * shade * 255.0)
                    .round()
                    .clamp(0.0, 255.0) as u8,
                (item.color[2] as f64 * shade * 255.0)
                    .round()
                    .clamp(0.0, 255.0) as u8,
            ];
            clip_near(&[a, b, c], k.near, &mut clipped);
            for i in 1..clipped.len().saturating_sub(1) {
                fill(
                    camera,
                    [clipped[0], clipped[i], clipped[i + 1]],
                    color,
                    &mut depth,
                    &mut rgb,
                );
            }
        }
    }
    for d in depth.iter_mut() {
        if !d.is_finite() || (*d as f64) > k.far {
            *d = 0.0;
        }
    }
    for (d, c) in depth.iter().zip(rgb.iter_mut()) {
        if *d == 0.0 {
            *c = [0, 0, 0];
        }
    }
    RgbdImage {
        width: w,
        height: h,
        rgb,
        depth,
    }
}

/// Sutherland–Hodgman against z ≥ near.
fn clip_near(tri: &[Vector3<f64>; 3], near: f64, out: &mut Vec<Vector3<f64>>) {
    out.clear();
    for i in 0..3 {
        let p = tri[i];
        let q = tri[(i + 1) % 3];
        let (pin, qin) = (p.z >= near, q.z >= near);
        if pin {
            out.push(p);
        }
        if pin != qin {
            let t = (near - p.z) / (q.z - p.z);
            out.push(p + (q - p) * t);
        }
    }
}

/// Fills one camera-space triangle (all vertices in front of the near plane), interpolating
/// 1/z linearly in screen space (perspective-correct depth).
fn fill(
    camera: &Camera,
    tri: [Vector3<f64>; 3],
    color: [u8; 3],
    depth: &mut [f32],
    rgb: &mut [[u8; 3]],
) {
    let k = camera.intrinsics;
    let s: [(f64, f64, f64); 3] =
        tri.map(|p| (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy, 1.0 / p.z));
    let area = edge(s[0], s[1], s[2].0, s[2].1);
    if area.abs() < 1e-12 {
        return;
    }
    // Orient so that the interior has positive edge functions.
    let (s0, s1, s2) = if area > 0.0 {
        (s[0], s[1], s[2])
    } else {
        (s[0], s[2], s[1])
    };
    let area = area.abs();
    let min_x = s0.0.min(s1.0).min(s2.0).floor().max(0.0) as usize;
    let max_x = (s0.0.max(s1.0).max(s2.0).ceil().min(k.width as f64)) as usize;
    let min_y = s0.1.min(s1.1).min(s2.1).floor().max(0.0) as usize;
    let max_y = (s0.1.max(s1.1).max(s2.1).ceil().min(k.height as f64)) as usize;
    if min_x >= max_x || min_y >= max_y {
        return;
    }
    // Top-left rule: pixels exactly on a shared edge belong to one triangle only.
    let bias = |a: (f64, f64, f64), b: (f64, f64, f64)| {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        if dy < 0.0 || (dy == 0.0 && dx > 0.0) {
            0.0
        } else {
            -1e-12
        }
    };
    let (b0, b1, b2) = (bias(s1, s2), bias(s2, s0), bias(s0, s1));
    for y in min_y..max_y {
        let py = y as f64 + 0.5;
        let row = y * k.width;
        for x in min_x..max_x {
            let px = x as f64 + 0.5;
            let w0 = edge(s1, s2, px, py);
            let w1 = edge(s2, s0, px, py);
            let w2 = edge(s0, s1, px, py);
            if w0 + b0 < 0.0 || w1 + b1 < 0.0 || w2 + b2 < 0.0 {
                continue;
            }
            let inv_z = (w0 * s0.2 + w1 * s1.2 + w2 * s2.2) / area;
            let z = (1.0 / inv_z) as f32;
            let i = row + x;
            if z < depth[i] {
                depth[i] = z;
                rgb[i] = color;
            }
        }
    }
}

#[inline]
fn edge(a: (f64, f64, f64), b: (f64, f64, f64), px: f64, py: f64) -> f64 {
    (b.0 - a.0) * (py - a.1) - (b.1 - a.1) * (px - a.0)
}

/// Depth by Bullet ray casting, one ray per pixel centre: the alternative the rasteriser was
/// measured against (`bench perception`). Camera-frame z, m; 0 for a miss.
pub fn raycast_depth(world: &World, camera: &Camera) -> Result<Vec<f32>> {
    let k = camera.intrinsics;
    let eye = camera.eye();
    let mut to = Vec::with_capacity(k.width * k.height);
    for v in 0..k.height {
        for u in 0..k.width {
            to.push(camera.back_project(u as f64 + 0.5, v as f64 + 0.5, k.far));
        }
    }
    let from = vec![eye; to.len()];
    let hits = world.ray_cast(&from, &to)?;
    Ok(hits
        .into_iter()
        .map(|f| f.map_or(0.0, |f| (f * k.far) as f32))
        .collect())
}
