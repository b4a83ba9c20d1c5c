//! Triangle meshes: procedural generation, OBJ import, mass properties, convexity.

use nalgebra::{Matrix3, Vector3};
use std::path::Path;

use crate::error::{Error, Result};

/// A triangle mesh in its own frame, metres. Triangles wind counter-clockwise seen from outside.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, m.
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// Mass properties of a solid per unit density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProps {
    /// Volume, m³.
    pub volume: f64,
    /// Centre of mass in the mesh frame, m.
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass per unit density, m⁵.
    pub inertia: Matrix3<f64>,
}

impl Mesh {
    /// Appends another mesh (its indices are shifted).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// The mesh moved by `offset`.
    pub fn translated(mut self, offset: [f64; 3]) -> Mesh {
        for v in &mut self.vertices {
            for k in 0..3 {
                v[k] += offset[k];
            }
        }
        self
    }

    /// The mesh scaled uniformly about its origin.
    pub fn scaled(mut self, s: f64) -> Mesh {
        for v in &mut self.vertices {
            for c in v.iter_mut() {
                *c *= s;
            }
        }
        self
    }

    /// Axis-aligned bounds: (min, max), m.
    pub fn aabb(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        (lo, hi)
    }

    /// Largest distance of a vertex from the origin, m.
    pub fn radius(&self) -> f64 {
        self.vertices
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .fold(0.0, f64::max)
    }

    /// Flat xyz slice of the vertices.
    pub fn flat_vertices(&self) -> Vec<f64> {
        self.vertices.iter().flatten().copied().collect()
    }

    /// Flat index slice of the triangles.
    pub fn flat_triangles(&self) -> Vec<u32> {
        self.triangles.iter().flatten().copied().collect()
    }

    /// Volume, centre of mass and inertia of the closed mesh at unit density
    /// (signed tetrahedra from the origin; exact for closed, consistently wound meshes).
    pub fn mass_props(&self) -> MassProps {
        let mut volume = 0.0;
        let mut first = Vector3::zeros();
        let mut second = Matrix3::zeros();
        for t in &self.triangles {
            let a = Vector3::from(self.vertices[t[0] as usize]);
            let b = Vector3::from(self.vertices[t[1] as usize]);
            let c = Vector3::from(self.vertices[t[2] as usize]);
            let v = a.dot(&b.cross(&c)) / 6.0;
            volume += v;
            let s = a + b + c;
            first += s * (v / 4.0);
            // ∫ x xᵀ dV over the tetrahedron (0, a, b, c).
            second +=
                (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose())
                    * (v / 20.0);
        }
        let com = if volume.abs() > 0.0 {
            first / volume
        } else {
            Vector3::zeros()
        };
        let second_com = second - com * com.transpose() * volume;
        let inertia = Matrix3::identity() * second_com.trace() - second_com;
        MassProps {
            volume,
            com,
            inertia,
        }
    }

    /// The volume of the vertices' convex hull (Bullet's hull computer), m³.
    pub fn hull_volume(&self) -> Result<f64> {
        crate::ffi::bullet::convex_hull_volume(self.vertices.as_flattened()).map_err(Error::bullet)
    }

    /// Whether the mesh is convex: its volume is within `rel` (e.g. 0.01) of its convex hull's.
    /// (Robust to the sliver triangles and rounded vertices of exported meshes, which defeat a
    /// face-plane test.)
    pub fn is_convex_by_volume(&self, rel: f64) -> Result<bool> {
        let v = self.mass_props().volume.abs();
        Ok(v > 0.0 && self.hull_volume()? <= v * (1.0 + rel))
    }

    /// Whether every vertex lies on the inner side of every face plane (within `tol`, m).
    pub fn is_convex(&self, tol: f64) -> bool {
        for t in &self.triangles {
            let a = Vector3::from(self.vertices[t[0] as usize]);
            let b = Vector3::from(self.vertices[t[1] as usize]);
            let c = Vector3::from(self.vertices[t[2] as usize]);
            let n = (b - a).cross(&(c - a));
            let len = n.norm();
            if len < 1e-15 {
                continue;
            }
            let n = n / len;
            if self
                .vertices
                .iter()
                .any(|v| (Vector3::from(*v) - a).dot(&n) > tol)
            {
                return false;
            }
        }
        true
    }

    /// Loads a triangulated OBJ file, scaled uniformly by `scale`.
    pub fn load_obj(path: &Path, scale: f64) -> Result<Mesh> {
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj(path, &opts).map_err(|e| Error::Mesh {
            path: path.into(),
            reason: e.to_string(),
        })?;
        let mut mesh = Mesh::default();
        for m in &models {
            let part = Mesh {
                vertices: m
                    .mesh
                    .positions
                    .chunks_exact(3)
                    .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
                    .collect(),
                triangles: m
                    .mesh
                    .indices
                    .chunks_exact(3)
                    .map(|t| [t[0], t[1], t[2]])
                    .collect(),
            };
            mesh.append(&part);
        }
        if mesh.triangles.is_empty() {
            return Err(Error::Mesh {
                path: path.into(),
                reason: "no triangles".into(),
            });
        }
        if mesh.vertices.iter().flatten().any(|c| !c.is_finite()) {
            return Err(Error::Mesh {
                path: path.into(),
                reason: "non-finite vertex".into(),
            });
        }
        Ok(mesh.scaled(scale))
    }

    /// Writes the mesh as an OBJ file.
    pub fn write_obj(&self, path: &Path) -> Result<()> {
        use std::fmt::Write;
        let mut s = String::from("# generated by pushgrasp\n");
        for v in &self.vertices {
            let _ = writeln!(s, "v {} {} {}", v[0], v[1], v[2]);
        }
        for t in &self.triangles {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        std::fs::write(path, s).map_err(|e| Error::io(path, e))
    }
}

// ---------------------------------------------------------------------------------------
// Procedural solids. Each is closed and wound outward; z is up.

/// A box of full size `w × d × h` centred on the origin.
pub fn cuboid(w: f64, d: f64, h: f64) -> Mesh {
    let (x, y, z) = (w / 2.0, d / 2.0, h / 2.0);
    let square = [[-x, -y], [x, -y], [x, y], [-x, y]];
    extrude(&square, -z, z)
}

/// A right prism: the convex or star-shaped (about its first-vertex fan centre) polygon
/// `outline` (counter-clockwise, xy) extruded from `z0` to `z1`.
pub fn extrude(outline: &[[f64; 2]], z0: f64, z1: f64) -> Mesh {
    let n = outline.len();
    let mut m = Mesh::default();
    for p in outline {
        m.vertices.push([p[0], p[1], z0]);
    }
    for p in outline {
        m.vertices.push([p[0], p[1], z1]);
    }
    let cx = outline.iter().map(|p| p[0]).sum::<f64>() / n as f64;
    let cy = outline.iter().map(|p| p[1]).sum::<f64>() / n as f64;
    let bottom = m.vertices.len() as u32;
    m.vertices.push([cx, cy, z0]);
    m.vertices.push([cx, cy, z1]);
    let top = bottom + 1;
    for i in 0..n as u32 {
        let j = (i + 1) % n as u32;
        let n32 = n as u32;
        m.triangles.push([i, j, j + n32]);
        m.triangles.push([i, j + n32, i + n32]);
        m.triangles.push([bottom, j, i]);
        m.triangles.push([top, i + n32, j + n32]);
    }
    m
}

/// A regular polygon of `n` sides with circumradius `r`, counter-clockwise.
pub fn regular_polygon(n: usize, r: f64, phase: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|i| {
            let a = phase + std::f64::consts::TAU * i as f64 / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// A solid of revolution about z from a closed profile of (radius, z) points, ordered
/// so that the solid's interior is on the left (i.e. counter-clockwise in the r–z plane).
/// Profile points with radius 0 are poles.
pub fn revolve(profile: &[[f64; 2]], segments: usize) -> Mesh {
    let mut m = Mesh::default();
    let np = profile.len();
    // index[i][s] = vertex of profile point i at segment s (poles share one vertex).
    let mut index = vec![vec![0u32; segments]; np];
    for (i, p) in profile.iter().enumerate() {
        if p[0].abs() < 1e-12 {
            let id = m.vertices.len() as u32;
            m.vertices.push([0.0, 0.0, p[1]]);
            index[i].iter_mut().for_each(|x| *x = id);
        } else {
            for (s, slot) in index[i].iter_mut().enumerate() {
                let a = std::f64::consts::TAU * s as f64 / segments as f64;
                *slot = m.vertices.len() as u32;
                m.vertices.push([p[0] * a.cos(), p[0] * a.sin(), p[1]]);
            }
        }
    }
    for i in 0..np {
        let j = (i + 1) % np;
        for s in 0..segments {
            let t = (s + 1) % segments;
            let (a, b, c, d) = (index[i][s], index[j][s], index[j][t], index[i][t]);
            // Interior on the left of i→j in (r, z): the outward side faces right.
            if a != d {
                m.triangles.push([a, d, b]);
            }
            if b != c {
                m.triangles.push([b, d, c]);
            }
        }
    }
    m.triangles
        .retain(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_mass_props_are_analytic() {
        let m = cuboid(0.1, 0.2, 0.3);
        let p = m.mass_props();
        assert!((p.volume - 0.006).abs() < 1e-12);
        assert!(p.com.norm() < 1e-12);
        let ixx = p.volume * (0.2f64.powi(2) + 0.3f64.powi(2)) / 12.0;
        assert!((p.inertia[(0, 0)] - ixx).abs() < 1e-12);
        assert!(m.is_convex(1e-9));
    }

    #[test]
    fn revolved_cylinder_has_positive_volume() {
        let r = 0.05;
        let h = 0.1;
        // Interior on the left: axis bottom → rim bottom → rim top → axis top.
        let m = revolve(&[[0.0, 0.0], [r, 0.0], [r, h], [0.0, h]], 64);
        let p = m.mass_props();
        let exact = std::f64::consts::PI * r * r * h;
        assert!(
            p.volume > 0.0 && (p.volume - exact).abs() / exact < 0.01,
            "{}",
            p.volume
        );
        assert!((p.com.z - h / 2.0).abs() < 1e-9);
    }
}
