//! The object catalogue: procedural training and novel shapes, the 12 YCB objects built from
//! their real dimensions and masses, and user meshes from OBJ files.
//!
//! Every object is an [`ObjectModel`]: a visual mesh in the object's own frame (whose origin is
//! what arrangement poses place), a collision description in the same frame, and a mass.

use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

use super::mesh::{cuboid, extrude, regular_polygon, revolve, Mesh};
use crate::config::HacdConfig;
use crate::error::{Error, Result};
use crate::ffi::bullet as ffi;

/// Collision geometry in the object frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Collision {
    /// A box centred on the origin with these half extents, m.
    Box { half: [f64; 3] },
    /// A z-axis cylinder centred on the origin, m.
    Cylinder { radius: f64, half_height: f64 },
    /// A sphere centred on the origin, m.
    Sphere { radius: f64 },
    /// One or more convex point sets (a compound when several), m.
    Convex(Vec<Vec<[f64; 3]>>),
}

/// Where a model's collision came from (reported so decompositions can be checked).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decomposition {
    /// An exact primitive or single convex hull.
    None,
    /// Convex parts built by construction.
    Parts,
    /// Bullet's HACD on a concave mesh.
    Hacd,
}

/// An object's geometry and inertia. Immutable once built; shared between scenes.
#[derive(Clone, Debug)]
pub struct ObjectModel {
    /// Catalogue name (e.g. "cube", "024_bowl") or the mesh file's stem.
    pub name: String,
    /// Visual mesh, object frame, m (shared with renderers).
    pub mesh: Arc<Mesh>,
    /// Collision geometry, object frame.
    pub collision: Collision,
    /// How the collision was obtained.
    pub decomposition: Decomposition,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the object frame, m.
    pub com: Vector3<f64>,
    /// Rotation from the body's principal frame to the object frame.
    pub principal: Rotation3<f64>,
    /// Principal moments of inertia, kg·m².
    pub inertia: [f64; 3],
    /// Where the model came from, so a scene can be written back.
    pub source: Source,
}

/// The origin of a model.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// A catalogue object, by name.
    Catalogue,
    /// An OBJ file with a uniform scale and an explicit mass (kg) if one was given.
    Mesh {
        path: std::path::PathBuf,
        scale: f64,
        mass: Option<f64>,
    },
}

impl ObjectModel {
    fn primitive(
        name: &str,
        mesh: Mesh,
        collision: Collision,
        mass: f64,
        inertia: [f64; 3],
    ) -> Self {
        Self {
            name: name.into(),
            mesh: Arc::new(mesh),
            collision,
            decomposition: Decomposition::None,
            mass,
            com: Vector3::zeros(),
            principal: Rotation3::identity(),
            inertia,
            source: Source::Catalogue,
        }
    }

    /// A solid box of full size w × d × h (m) and mass (kg).
    pub fn cuboid(name: &str, w: f64, d: f64, h: f64, mass: f64) -> Self {
        let i = [
            mass * (d * d + h * h) / 12.0,
            mass * (w * w + h * h) / 12.0,
            mass * (w * w + d * d) / 12.0,
        ];
        Self::primitive(
            name,
            cuboid(w, d, h),
            Collision::Box {
                half: [w / 2.0, d / 2.0, h / 2.0],
            },
            mass,
            i,
        )
    }

    /// A solid z-axis cylinder of radius r and height h (m), centred on the origin.
    pub fn cylinder(name: &str, r: f64, h: f64, mass: f64) -> Self {
        let mesh = extrude(&regular_polygon(64, r, 0.0), -h / 2.0, h / 2.0);
        let ixx = mass * (3.0 * r * r + h * h) / 12.0;
        Self::primitive(
            name,
            mesh,
            Collision::Cylinder {
                radius: r,
                half_height: h / 2.0,
            },
            mass,
            [ixx, ixx, mass * r * r / 2.0],
        )
    }

    /// A solid sphere of radius r (m).
    pub fn sphere(name: &str, r: f64, mass: f64) -> Self {
        let profile: Vec<[f64; 2]> = (0..=12)
            .map(|i| {
                let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 12.0;
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let i = 0.4 * mass * r * r;
        Self::primitive(
            name,
            revolve(&profile, 24),
            Collision::Sphere { radius: r },
            mass,
            [i, i, i],
        )
    }

    /// A convex solid: collision is the hull of the mesh's vertices.
    pub fn convex(name: &str, mesh: Mesh, mass: f64) -> Result<Self> {
        let props = mesh.mass_props();
        let hull = vec![mesh.vertices.clone()];
        Self::from_parts(name, mesh, hull, Decomposition::None, props, mass)
    }

    /// A solid made of non-overlapping convex parts; the visual mesh is their union.
    pub fn compound(name: &str, parts: Vec<Mesh>, mass: f64) -> Result<Self> {
        let mut mesh = Mesh::default();
        for p in &parts {
            mesh.append(p);
        }
        let props = mesh.mass_props();
        let hulls = parts.into_iter().map(|p| p.vertices).collect();
        Self::from_parts(name, mesh, hulls, Decomposition::Parts, props, mass)
    }

    /// A concave closed mesh decomposed with HACD (results cached per name and parameters),
    /// plus optional extra convex parts (e.g. a mug's handle) that are already convex.
    /// `concavity_scale` multiplies the configured concavity (HACD's concavity is relative to
    /// the object's size, so a shallow dish needs a finer threshold to keep its hollow).
    pub fn concave(
        name: &str,
        body: Mesh,
        extra: Vec<Mesh>,
        mass: f64,
        hacd: &HacdConfig,
        concavity_scale: f64,
    ) -> Result<Self> {
        let params = HacdConfig {
            concavity: hacd.concavity * concavity_scale,
            ..*hacd
        };
        let mut hulls = decompose_cached(name, &body, &params)?;
        let mut mesh = body;
        for p in &extra {
            mesh.append(p);
        }
        hulls.extend(extra.into_iter().map(|p| p.vertices));
        let props = mesh.mass_props();
        Self::from_parts(name, mesh, hulls, Decomposition::Hacd, props, mass)
    }

    /// A user mesh from an OBJ file: a single hull when convex, HACD otherwise; mass from
    /// `mass` (kg) or from `density` (kg/m³) times the closed mesh's volume.
    pub fn from_obj(
        path: &Path,
        scale: f64,
        mass: Option<f64>,
        density: f64,
        hacd: &HacdConfig,
    ) -> Result<Self> {
        let given_mass = mass;
        let mesh = Mesh::load_obj(path, scale)?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "mesh".into());
        let props = mesh.mass_props();
        let volume = props.volume.abs();
        let mass = match mass {
            Some(m) => m,
            None if volume > 1e-12 => volume * density,
            None => {
                return Err(Error::Mesh {
                    path: path.into(),
                    reason: "mesh is not closed (zero volume); give a mass".into(),
                })
            }
        };
        let key = format!("{}@{}", path.display(), scale);
        // One hull when the mesh is convex (its volume within 1 % of its hull's); HACD only
        // for concave meshes (docs/decisions.md "Objects").
        let convex = mesh.is_convex_by_volume(CONVEX_VOLUME_TOLERANCE)?;
        let hulls = if convex {
            vec![mesh.vertices.clone()]
        } else {
            decompose_cached(&key, &mesh, hacd)?
        };
        let dec = if convex {
            Decomposition::None
        } else {
            Decomposition::Hacd
        };
        let mut model =
            Self::from_parts(&name, mesh, hulls, dec, props, mass).map_err(|e| Error::Mesh {
                path: path.into(),
                reason: e.to_string(),
            })?;
        model.source = Source::Mesh {
            path: path.into(),
            scale,
            mass: given_mass,
        };
        Ok(model)
    }

    fn from_parts(
        name: &str,
        mesh: Mesh,
        hulls: Vec<Vec<[f64; 3]>>,
        decomposition: Decomposition,
        props: super::mesh::MassProps,
        mass: f64,
    ) -> Result<Self> {
        if !(mass.is_finite() && mass > 0.0) {
            return Err(Error::invalid(
                format!("mass of {name}"),
                format!("must be > 0 kg, got {mass}"),
            ));
        }
        if props.volume <= 0.0 {
            return Err(Error::invalid(
                format!("mesh of {name}"),
                "has no positive volume (open or inside-out)",
            ));
        }
        let density = mass / props.volume;
        let (principal, inertia) = principal_axes(props.inertia * density);
        Ok(Self {
            name: name.into(),
            mesh: Arc::new(mesh),
            collision: Collision::Convex(hulls),
            decomposition,
            mass,
            com: props.com,
            principal,
            inertia,
            source: Source::Catalogue,
        })
    }

    /// Collision geometry expressed in the body (principal) frame, as Bullet wants it.
    pub(crate) fn body_collision(&self) -> Collision {
        match &self.collision {
            Collision::Convex(parts) => {
                let inv = self.principal.inverse();
                Collision::Convex(
                    parts
                        .iter()
                        .map(|p| {
                            p.iter()
                                .map(|v| (inv * (Vector3::from(*v) - self.com)).into())
                                .collect()
                        })
                        .collect(),
                )
            }
            c => c.clone(),
        }
    }

    /// The visual mesh, shared.
    pub fn render_mesh(&self) -> Arc<Mesh> {
        self.mesh.clone()
    }

    /// The full size of the visual mesh's axis-aligned bounds in the object frame, m.
    pub fn extent(&self) -> [f64; 3] {
        let (lo, hi) = self.mesh.aabb();
        [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
    }

    pub(crate) fn material(&self, sim: &crate::config::SimConfig) -> ffi::Material {
        // Thin objects (the plate) get continuous collision.
        let thin = self.extent().iter().cloned().fold(f64::INFINITY, f64::min);
        ffi::Material {
            mass: self.mass,
            inertia: self.inertia,
            friction: sim.friction,
            rolling_friction: sim.rolling_friction,
            spinning_friction: sim.spinning_friction,
            restitution: sim.restitution,
            margin: sim.collision_margin_m,
            ccd_radius: if thin < 0.03 { thin / 4.0 } else { 0.0 },
        }
    }
}

/// Eigen-decomposition of a symmetric inertia tensor into a right-handed rotation
/// (columns = principal axes, sorted by moment) and the moments.
fn principal_axes(i: Matrix3<f64>) -> (Rotation3<f64>, [f64; 3]) {
    // Axes already principal (every symmetric procedural shape): keep the object's own axes
    // rather than an arbitrary basis of a degenerate eigenspace.
    let diag_max = i[(0, 0)].abs().max(i[(1, 1)].abs()).max(i[(2, 2)].abs());
    let off_max = i[(0, 1)].abs().max(i[(0, 2)].abs()).max(i[(1, 2)].abs());
    if off_max <= 1e-9 * diag_max {
        return (
            Rotation3::identity(),
            [i[(0, 0)], i[(1, 1)], i[(2, 2)]].map(|x| x.max(1e-12)),
        );
    }
    let eig = i.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let mut m = Matrix3::zeros();
    for (col, &k) in order.iter().enumerate() {
        m.set_column(col, &eig.eigenvectors.column(k));
    }
    if m.determinant() < 0.0 {
        let c = -m.column(2);
        m.set_column(2, &c);
    }
    let moments = [
        eig.eigenvalues[order[0]],
        eig.eigenvalues[order[1]],
        eig.eigenvalues[order[2]],
    ];
    (
        Rotation3::from_matrix_unchecked(m),
        moments.map(|x| x.max(1e-12)),
    )
}

/// A mesh whose volume is within this fraction of its convex hull's is convex.
pub const CONVEX_VOLUME_TOLERANCE: f64 = 0.01;

/// Convex hulls (points) of decomposed meshes, by mesh and HACD parameters.
type HullCache = Mutex<HashMap<String, Vec<Vec<[f64; 3]>>>>;

fn decompose_cached(key: &str, mesh: &Mesh, hacd: &HacdConfig) -> Result<Vec<Vec<[f64; 3]>>> {
    static CACHE: OnceLock<HullCache> = OnceLock::new();
    let cache_key = format!("{key}|{hacd:?}");
    let cache = CACHE.get_or_init(Default::default);
    if let Some(h) = cache.lock().expect("hacd cache").get(&cache_key) {
        return Ok(h.clone());
    }
    let params = ffi::HacdParams {
        min_clusters: hacd.min_clusters,
        max_vertices_per_hull: hacd.max_vertices_per_hull,
        concavity: hacd.concavity,
        compacity_weight: hacd.compacity_weight,
        volume_weight: hacd.volume_weight,
        add_extra_dist_points: true,
        add_faces_points: true,
    };
    let set = ffi::hacd_decompose(&mesh.flat_vertices(), &mesh.flat_triangles(), &params)
        .map_err(Error::bullet)?;
    let mut hulls = Vec::with_capacity(set.sizes.len());
    let mut start = 0usize;
    for &n in &set.sizes {
        let n = n as usize;
        hulls.push(
            set.points[start * 3..(start + n) * 3]
                .chunks_exact(3)
                .map(|p| [p[0], p[1], p[2]])
                .collect(),
        );
        start += n;
    }
    tracing::debug!(name = key, hulls = hulls.len(), "HACD decomposition");
    cache
        .lock()
        .expect("hacd cache")
        .insert(cache_key, hulls.clone());
    Ok(hulls)
}

// ---------------------------------------------------------------------------------------
// The catalogue.

/// Named sets of catalogue objects (DESIGN.md "Suites").
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeSet {
    /// The 5 basic training shapes.
    Train,
    /// The training shapes plus 5 novel shapes.
    Test,
    /// The 12 YCB objects.
    Ycb,
}

/// The 5 training shapes.
pub const TRAIN_SHAPES: [&str; 5] = [
    "cube",
    "cuboid",
    "cylinder",
    "triangular_prism",
    "half_cylinder",
];
/// The 5 novel test shapes.
pub const NOVEL_SHAPES: [&str; 5] = ["arch", "l_block", "hexagonal_prism", "cone", "cross"];
/// The 12 YCB objects of the paper's suite.
pub const YCB_OBJECTS: [&str; 12] = [
    "001_chips_can",
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "008_pudding_box",
    "009_gelatin_box",
    "015_peach",
    "016_pear",
    "024_bowl",
    "025_mug",
    "029_plate",
    "065_a_cups",
];

impl ShapeSet {
    /// The catalogue names in the set.
    pub fn names(&self) -> Vec<&'static str> {
        match self {
            ShapeSet::Train => TRAIN_SHAPES.to_vec(),
            ShapeSet::Test => TRAIN_SHAPES
                .iter()
                .chain(NOVEL_SHAPES.iter())
                .copied()
                .collect(),
            ShapeSet::Ycb => YCB_OBJECTS.to_vec(),
        }
    }
}

/// Density of the procedural blocks, kg/m³ (wood-like; a 4 cm cube weighs 38 g).
pub const BLOCK_DENSITY: f64 = 600.0;

/// Every catalogue name.
pub fn catalogue_names() -> Vec<&'static str> {
    TRAIN_SHAPES
        .iter()
        .chain(NOVEL_SHAPES.iter())
        .chain(YCB_OBJECTS.iter())
        .copied()
        .collect()
}

/// Builds the catalogue object `name`, or `None` when there is no such object.
pub fn catalogue(name: &str, hacd: &HacdConfig) -> Option<Result<Arc<ObjectModel>>> {
    let m = build(name, hacd)?;
    Some(m.map(Arc::new))
}

fn block_mass(mesh: &Mesh) -> f64 {
    mesh.mass_props().volume * BLOCK_DENSITY
}

fn build(name: &str, hacd: &HacdConfig) -> Option<Result<ObjectModel>> {
    use std::f64::consts::PI;
    let r = match name {
        // --- training blocks (a few cm, like VPG's) ---
        "cube" => Ok(ObjectModel::cuboid(
            name,
            0.04,
            0.04,
            0.04,
            0.04f64.powi(3) * BLOCK_DENSITY,
        )),
        "cuboid" => Ok(ObjectModel::cuboid(
            name,
            0.08,
            0.04,
            0.04,
            0.08 * 0.04 * 0.04 * BLOCK_DENSITY,
        )),
        "cylinder" => Ok(ObjectModel::cylinder(
            name,
            0.02,
            0.05,
            PI * 0.02 * 0.02 * 0.05 * BLOCK_DENSITY,
        )),
        "triangular_prism" => {
            // Equilateral triangle of side 5 cm, 4 cm long; the origin is the bounding-box centre.
            let s = 0.05;
            let h = s * 3f64.sqrt() / 2.0;
            let tri = [[-s / 2.0, -h / 2.0], [s / 2.0, -h / 2.0], [0.0, h / 2.0]];
            let mesh = extrude(&tri, -0.02, 0.02);
            let mass = block_mass(&mesh);
            ObjectModel::convex(name, mesh, mass)
        }
        "half_cylinder" => {
            // Radius 2.5 cm, 5 cm long, flat face down; origin at the bounding-box centre.
            let r = 0.025;
            let arc: Vec<[f64; 2]> = (0..=16)
                .map(|i| {
                    let a = PI * i as f64 / 16.0;
                    [r * a.cos(), r * a.sin() - r / 2.0]
                })
                .collect();
            // arc runs counter-clockwise from +x over the top; in the xz plane as (x, z).
            let mesh = extrude_xz(&arc, 0.05);
            let mass = block_mass(&mesh);
            ObjectModel::convex(name, mesh, mass)
        }
        // --- novel shapes ---
        "arch" => {
            // 8 × 4 × 4 cm with a 4 × 2 cm opening: two pillars and a beam, non-overlapping.
            let parts = vec![
                cuboid(0.02, 0.04, 0.02).translated([-0.03, 0.0, -0.01]),
                cuboid(0.02, 0.04, 0.02).translated([0.03, 0.0, -0.01]),
                cuboid(0.08, 0.04, 0.02).translated([0.0, 0.0, 0.01]),
            ];
            let mass = parts.iter().map(block_mass).sum();
            ObjectModel::compound(name, parts, mass)
        }
        "l_block" => {
            // Legs 6 cm and 4 cm, 2 cm wide, 3 cm tall.
            let parts = vec![
                cuboid(0.06, 0.02, 0.03).translated([0.0, -0.01, 0.0]),
                cuboid(0.02, 0.02, 0.03).translated([-0.02, 0.01, 0.0]),
            ];
            let mass = parts.iter().map(block_mass).sum();
            ObjectModel::compound(name, parts, mass)
        }
        "hexagonal_prism" => {
            let mesh = extrude(&regular_polygon(6, 0.025, 0.0), -0.02, 0.02);
            let mass = block_mass(&mesh);
            ObjectModel::convex(name, mesh, mass)
        }
        "cone" => {
            // Radius 2.5 cm, height 5 cm; origin at the bounding-box centre.
            let mesh = revolve(&[[0.0, -0.025], [0.025, -0.025], [0.0, 0.025]], 32);
            let mass = block_mass(&mesh);
            ObjectModel::convex(name, mesh, mass)
        }
        "cross" => {
            // 6 × 6 cm plus sign, arms 2 cm wide, 2 cm thick: a bar and two half-arms.
            let parts = vec![
                cuboid(0.06, 0.02, 0.02),
                cuboid(0.02, 0.02, 0.02).translated([0.0, 0.02, 0.0]),
                cuboid(0.02, 0.02, 0.02).translated([0.0, -0.02, 0.0]),
            ];
            let mass = parts.iter().map(block_mass).sum();
            ObjectModel::compound(name, parts, mass)
        }
        // --- YCB, from real dimensions (m) and masses (kg) ---
        "001_chips_can" => Ok(ObjectModel::cylinder(name, 0.0375, 0.250, 0.205)),
        "003_cracker_box" => Ok(ObjectModel::cuboid(name, 0.060, 0.158, 0.210, 0.411)),
        "004_sugar_box" => Ok(ObjectModel::cuboid(name, 0.038, 0.089, 0.175, 0.514)),
        "005_tomato_soup_can" => Ok(ObjectModel::cylinder(name, 0.033, 0.101, 0.349)),
        "008_pudding_box" => Ok(ObjectModel::cuboid(name, 0.035, 0.110, 0.089, 0.187)),
        "009_gelatin_box" => Ok(ObjectModel::cuboid(name, 0.028, 0.085, 0.073, 0.097)),
        "015_peach" => Ok(ObjectModel::sphere(name, 0.0295, 0.033)),
        "016_pear" => {
            // Ø66 × 100 mm: a bulb below a narrower neck; collision is its convex hull.
            let profile = pear_profile();
            ObjectModel::convex(name, revolve(&profile, 24), 0.049)
        }
        "024_bowl" => {
            // Ø159 × 53 mm, 4 mm wall, foot Ø70 mm.
            let outer = [
                [0.035, 0.0],
                [0.055, 0.012],
                [0.070, 0.030],
                [0.0795, 0.053],
            ];
            let body = revolve(&shell_profile(&outer, 0.004, 0.004), 32);
            ObjectModel::concave(name, body, vec![], 0.147, hacd, 1.0)
        }
        "025_mug" => {
            // Body Ø80 × 82 mm, 4 mm wall, 6 mm floor; handle on +x from three boxes.
            let outer = [[0.040, 0.0], [0.040, 0.082]];
            let body =
                revolve(&shell_profile(&outer, 0.004, 0.006), 32).translated([0.0, 0.0, -0.041]);
            let handle = vec![
                cuboid(0.026, 0.012, 0.010).translated([0.040 + 0.013 - 0.001, 0.0, 0.020]),
                cuboid(0.026, 0.012, 0.010).translated([0.040 + 0.013 - 0.001, 0.0, -0.020]),
                cuboid(0.010, 0.012, 0.030).translated([0.040 + 0.026 - 0.006, 0.0, 0.0]),
            ];
            ObjectModel::concave(name, body, handle, 0.118, hacd, 1.0)
        }
        "029_plate" => {
            // Ø258 × 24 mm, 4 mm thick, flat centre Ø160 mm.
            let outer = [[0.080, 0.0], [0.110, 0.012], [0.129, 0.024]];
            let body = revolve(&shell_profile(&outer, 0.004, 0.004), 48);
            // 24 mm deep over 258 mm: at the default concavity HACD would fill the dish.
            ObjectModel::concave(name, body, vec![], 0.279, hacd, 0.3)
        }
        "065_a_cups" => {
            // Ø55 × 60 mm, tapering to Ø45 at the base, 2 mm wall.
            let outer = [[0.0225, 0.0], [0.0275, 0.060]];
            let body =
                revolve(&shell_profile(&outer, 0.002, 0.002), 32).translated([0.0, 0.0, -0.030]);
            ObjectModel::concave(name, body, vec![], 0.013, hacd, 1.0)
        }
        _ => return None,
    };
    Some(r)
}

/// Extrudes an (x, z) outline (counter-clockwise seen from −y) along y, centred.
fn extrude_xz(outline: &[[f64; 2]], length: f64) -> Mesh {
    // Build along z, then rotate z→y: (x, y, z) ↦ (x, −z, y) keeps handedness.
    let m = extrude(outline, -length / 2.0, length / 2.0);
    Mesh {
        vertices: m.vertices.iter().map(|v| [v[0], -v[2], v[1]]).collect(),
        triangles: m.triangles,
    }
}

/// A closed profile (radius, z) of a thin-walled open vessel: from the axis along the floor,
/// up the outer wall `outer` (from foot to rim), over the rim, and down the inner wall offset
/// by `wall` to a floor `floor` thick. Interior on the left (see `revolve`).
fn shell_profile(outer: &[[f64; 2]], wall: f64, floor: f64) -> Vec<[f64; 2]> {
    let mut p = vec![[0.0, 0.0]];
    p.extend_from_slice(outer);
    let inner: Vec<[f64; 2]> = outer
        .iter()
        .rev()
        .map(|q| [q[0] - wall, q[1].max(floor)])
        .collect();
    p.extend(inner);
    // The inner wall's foot meets the floor.
    let last = *p.last().expect("profile");
    p.pop();
    p.push([last[0], floor]);
    p.push([0.0, floor]);
    p
}

fn pear_profile() -> Vec<[f64; 2]> {
    // (radius, z) from the bottom pole to the top pole, 100 mm tall, bulb Ø66 at 35 mm.
    let pts = [
        [0.0, 0.0],
        [0.020, 0.004],
        [0.030, 0.015],
        [0.033, 0.035],
        [0.030, 0.055],
        [0.022, 0.072],
        [0.016, 0.085],
        [0.010, 0.096],
        [0.0, 0.100],
    ];
    pts.iter().map(|p| [p[0], p[1] - 0.050]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalogue_object_builds_with_positive_mass() {
        let hacd = HacdConfig::default();
        for name in catalogue_names() {
            let m = catalogue(name, &hacd)
                .expect("known")
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(m.mass > 0.0 && m.inertia.iter().all(|&i| i > 0.0), "{name}");
            assert!(
                m.mesh.mass_props().volume > 0.0,
                "{name} mesh is inside out"
            );
        }
        assert!(catalogue("no_such_thing", &hacd).is_none());
    }
}
