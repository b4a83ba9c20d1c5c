//! Scenes: seeded random clutter, YCB placement rules, arrangement files in the project's
//! JSON format and in VPG's test-case text format, and writing a settled scene back.

use nalgebra::{Isometry3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::objects::{catalogue, ObjectModel, ShapeSet, Source};
use super::world::{Settle, World};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::rng::Seeds;

/// Colours objects are drawn from (VPG's palette), RGB in [0, 1].
pub const PALETTE: [[f32; 3]; 10] = [
    [78.0 / 255.0, 121.0 / 255.0, 167.0 / 255.0],
    [89.0 / 255.0, 161.0 / 255.0, 79.0 / 255.0],
    [156.0 / 255.0, 117.0 / 255.0, 95.0 / 255.0],
    [242.0 / 255.0, 142.0 / 255.0, 43.0 / 255.0],
    [237.0 / 255.0, 201.0 / 255.0, 72.0 / 255.0],
    [186.0 / 255.0, 176.0 / 255.0, 172.0 / 255.0],
    [1.0, 87.0 / 255.0, 89.0 / 255.0],
    [176.0 / 255.0, 122.0 / 255.0, 161.0 / 255.0],
    [118.0 / 255.0, 183.0 / 255.0, 178.0 / 255.0],
    [1.0, 157.0 / 255.0, 167.0 / 255.0],
];

/// Density assumed for user meshes without a mass, kg/m³.
pub const DEFAULT_MESH_DENSITY: f64 = 600.0;

/// The project's arrangement format (`.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Always "pushgrasp-scene".
    pub format: String,
    /// Format version, 1.
    pub version: u32,
    /// The objects, in the order they are added.
    pub objects: Vec<ObjectSpec>,
}

/// One object of an arrangement: a catalogue kind or a mesh file, and its pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Catalogue name (e.g. "cube", "024_bowl"); exactly one of `kind` and `mesh`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// OBJ file, relative to the mesh directory (or absolute).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<PathBuf>,
    /// Uniform scale of a mesh. Default 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub scale: f64,
    /// Mass of a mesh, kg; default: its volume × 600 kg/m³.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_kg: Option<f64>,
    /// RGB in [0, 1].
    pub color: [f32; 3],
    /// Position of the object's origin, m, world frame.
    pub position: [f64; 3],
    /// Orientation as a unit quaternion [x, y, z, w].
    pub orientation: [f64; 4],
}

fn one() -> f64 {
    1.0
}
fn is_one(v: &f64) -> bool {
    *v == 1.0
}

/// An object ready to be added to a world.
#[derive(Clone, Debug)]
pub struct Placement {
    pub model: Arc<ObjectModel>,
    /// Pose of the object's origin, world frame.
    pub pose: Isometry3<f64>,
    pub color: [f32; 3],
    /// Where the file lists it ("line 3", "objects[2]"), for reports and errors.
    pub origin: String,
}

/// A listed object that started inside the table or another object and was moved out
/// before the dynamics started (without gaining velocity).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Correction {
    /// Where the file lists it.
    pub origin: String,
    pub name: String,
    /// The deepest overlap it started with, mm.
    pub depth_mm: f64,
    /// What it overlapped first: "table" or the other object's origin.
    pub against: String,
    /// How far it was moved, mm (world x, y, z).
    pub moved_mm: [f64; 3],
}

/// A loaded arrangement: what to place and how many listed objects were skipped.
#[derive(Clone, Debug)]
pub struct Arrangement {
    pub placements: Vec<Placement>,
    /// Objects listed outside the workspace (not loaded).
    pub skipped: usize,
}

/// What a scene ended as.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneReport {
    /// Objects placed or dropped.
    pub objects: usize,
    /// Objects whose centre of mass is inside the workspace after settling.
    pub objects_in_workspace: usize,
    /// Objects listed outside the workspace and not loaded.
    pub skipped: usize,
    /// Objects that fell off the table and were removed.
    pub fallen: usize,
    /// Ticks of the final settle.
    pub settle_ticks: u64,
    /// Whether the final settle came to rest before its cap.
    pub settled: bool,
    /// Simulated seconds from the first drop to rest.
    pub sim_seconds: f64,
    /// Hash of the raw bits of every final pose, hexadecimal.
    pub state_hash: String,
    /// Arrangements: the largest horizontal move of any object from its listed position
    /// during the settle (corrections included), mm; 0 for random clutter.
    pub max_displacement_mm: f64,
    /// Arrangements: the largest rotation of any object from its listed orientation, degrees.
    pub max_rotation_deg: f64,
    /// Arrangements: objects moved out of an overlap before the dynamics started.
    pub corrections: Vec<Correction>,
    /// Random clutter: drops made again because the object left the workspace or the table
    /// while the scene was built (`scene.redrop_rounds`).
    pub redropped: usize,
}

fn pose_of(position: [f64; 3], q: [f64; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

/// A uniformly random rotation (Shoemake's method).
fn random_rotation(rng: &mut impl Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.gen(), rng.gen(), rng.gen());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::from_quaternion(Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ))
}

/// Builds catalogue object `name`, as an error when unknown.
pub fn model(name: &str, cfg: &Config) -> Result<Arc<ObjectModel>> {
    catalogue(name, &cfg.sim.hacd).unwrap_or_else(|| {
        Err(Error::invalid(
            "object kind",
            format!("unknown catalogue object '{name}'"),
        ))
    })
}

/// Refuses an object count of 0 or more than `scene.max_objects` (what the table holds).
pub fn check_count(n: usize, cfg: &Config) -> Result<()> {
    if n == 0 || n > cfg.scene.max_objects {
        return Err(Error::invalid(
            "--objects",
            format!(
                "{n}: a scene holds 1 to {} objects (scene.max_objects)",
                cfg.scene.max_objects
            ),
        ));
    }
    Ok(())
}

/// One planned drop of the random-clutter generator (its height is chosen at drop time).
#[derive(Clone, Debug)]
pub struct Drop {
    pub model: Arc<ObjectModel>,
    /// x, y of the object's origin, m.
    pub xy: [f64; 2],
    pub rotation: UnitQuaternion<f64>,
    pub color: [f32; 3],
}

/// Plans `n` drops from `set` (random position, orientation and colour from the "scene"
/// stream). YCB objects are drawn without replacement; the cracker box only stands; the
/// plate comes last, so it lands on top of the others.
pub fn plan_drops(set: ShapeSet, n: usize, seeds: &Seeds, cfg: &Config) -> Result<Vec<Drop>> {
    check_count(n, cfg)?;
    let mut rng = seeds.stream("scene");
    let names = set.names();
    let chosen: Vec<&str> = match set {
        ShapeSet::Ycb => {
            if n > names.len() {
                return Err(Error::invalid(
                    "--objects",
                    format!("the YCB set has {} objects, asked for {n}", names.len()),
                ));
            }
            let mut pick: Vec<&str> = names.choose_multiple(&mut rng, n).copied().collect();
            if let Some(i) = pick.iter().position(|&p| p == "029_plate") {
                let plate = pick.remove(i);
                pick.push(plate);
            }
            pick
        }
        _ => (0..n)
            .map(|_| *names.choose(&mut rng).expect("non-empty set"))
            .collect(),
    };
    let mut drops = Vec::with_capacity(n);
    for name in chosen {
        let model = model(name, cfg)?;
        let (xy, rotation) = drop_pose(&model, &mut rng, cfg);
        let color = PALETTE[rng.gen_range(0..PALETTE.len())];
        drops.push(Drop {
            model,
            xy,
            rotation,
            color,
        });
    }
    Ok(drops)
}

/// Adds one planned drop just above the highest body under its footprint, so that it
/// starts clear of everything and falls as little as possible.
pub fn add_drop(world: &mut World, drop: &Drop, cfg: &Config) -> Result<super::ObjectId> {
    let r = drop.model.mesh.radius();
    let [x, y] = drop.xy;
    let mut top: f64 = 0.0;
    for (id, _) in world.objects() {
        let (lo, hi) = world.aabb(id)?;
        if lo[0] <= x + r && hi[0] >= x - r && lo[1] <= y + r && hi[1] >= y - r {
            top = top.max(hi[2]);
        }
    }
    let z = top + r + cfg.scene.drop_gap_m;
    let pose = Isometry3::from_parts(Translation3::new(drop.xy[0], drop.xy[1], z), drop.rotation);
    world.add(drop.model.clone(), &pose, drop.color)
}

/// Ticks between drops at the world's step.
pub fn drop_interval_ticks(cfg: &Config, dt: f64) -> u64 {
    (cfg.scene.drop_interval_s / dt).round() as u64
}

/// Drops `n` objects from `set` one after another (see [`plan_drops`]), then settles.
pub fn random_clutter(
    world: &mut World,
    set: ShapeSet,
    n: usize,
    seeds: &Seeds,
    cfg: &Config,
) -> Result<SceneReport> {
    random_clutter_with(world, set, n, seeds, cfg, &|_, _| {})
}

/// [`random_clutter`], telling `progress(objects dropped, n)` after each drop.
pub fn random_clutter_with(
    world: &mut World,
    set: ShapeSet,
    n: usize,
    seeds: &Seeds,
    cfg: &Config,
    progress: &dyn Fn(usize, usize),
) -> Result<SceneReport> {
    let start_tick = world.tick();
    let interval = drop_interval_ticks(cfg, world.config().dt_s);
    let mut placed = Vec::with_capacity(n);
    for (k, drop) in plan_drops(set, n, seeds, cfg)?.into_iter().enumerate() {
        placed.push((add_drop(world, &drop, cfg)?, drop));
        world.step(interval)?;
        progress(k + 1, n);
    }
    let mut settle = world.settle()?;
    // Objects that rolled or bounced out (or off the table) are dropped again, at new poses
    // from a stream of their own (the first drops do not depend on how many are redone).
    let mut rng = seeds.stream("scene-redrop");
    let mut redropped = 0;
    for _ in 0..cfg.scene.redrop_rounds {
        let mut again = Vec::new();
        for (id, drop) in &mut placed {
            let present = world.objects().any(|(o, _)| o == *id);
            if present {
                let c = world.centre_of_mass(*id)?;
                if cfg.workspace.contains_xy([c.x, c.y, c.z]) {
                    continue;
                }
                world.remove(*id, super::world::RemovalReason::Redropped)?;
            }
            again.push((id, drop));
        }
        if again.is_empty() {
            break;
        }
        for (id, drop) in again {
            let fresh = redraw(drop, &mut rng, cfg);
            *id = add_drop(world, &fresh, cfg)?;
            *drop = fresh;
            redropped += 1;
            world.step(interval)?;
        }
        settle = world.settle()?;
    }
    let mut r = report(world, cfg, n, 0, settle, start_tick)?;
    r.redropped = redropped;
    Ok(r)
}

/// A random drop position and orientation for `model` (the cracker box only stands, turned
/// about z). The position keeps [`drop_reach`] inside the workspace edge.
fn drop_pose(
    model: &ObjectModel,
    rng: &mut impl Rng,
    cfg: &Config,
) -> ([f64; 2], UnitQuaternion<f64>) {
    let ws = cfg.workspace;
    let half_w = (ws.x[1] - ws.x[0]).min(ws.y[1] - ws.y[0]) / 2.0;
    // An object wider than the workspace keeps a sliver of range rather than an empty one.
    let inset = drop_reach(model, cfg).min(half_w - 1e-3);
    let x = rng.gen_range(ws.x[0] + inset..ws.x[1] - inset);
    let y = rng.gen_range(ws.y[0] + inset..ws.y[1] - inset);
    let rotation = if stands_only(&model.name) {
        UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            rng.gen_range(0.0..std::f64::consts::TAU),
        )
    } else {
        random_rotation(rng)
    };
    ([x, y], rotation)
}

/// Objects dropped standing, turned only about z.
fn stands_only(name: &str) -> bool {
    name == "003_cracker_box"
}

/// How far inside the workspace edge `model`'s drop position keeps: `scene.drop_inset_m`, or
/// farther where the object reaches farther from its origin in any orientation it can be
/// dropped in (its radius; for an object that only stands, its horizontal radius), so that
/// no object starts over the edge (the YCB plate is 26 cm across).
pub fn drop_reach(model: &ObjectModel, cfg: &Config) -> f64 {
    let reach = if stands_only(&model.name) {
        model
            .mesh
            .vertices
            .iter()
            .map(|v| v[0].hypot(v[1]))
            .fold(0.0, f64::max)
    } else {
        model.mesh.radius()
    };
    cfg.scene.drop_inset_m.max(reach)
}

/// The same object and colour at a new random pose.
fn redraw(drop: &Drop, rng: &mut impl Rng, cfg: &Config) -> Drop {
    let (xy, rotation) = drop_pose(&drop.model, rng, cfg);
    Drop {
        model: drop.model.clone(),
        xy,
        rotation,
        color: drop.color,
    }
}

/// Overlaps shallower than this are contact, not an error in the file, m.
const OVERLAP_TOLERANCE_M: f64 = 0.0002;
/// Separation passes before giving up on an arrangement that cannot be pulled apart.
const SEPARATION_PASSES: usize = 200;

/// One object's overlap at placement: its deepest depth (m), with what (`None` = the table,
/// else the index of the other object), and the correction it received (m).
type Overlap = (f64, Option<usize>, Vector3<f64>);

/// Moves every object of `ids` out of the table and out of each other by position alone
/// (each overlapping pair split half and half, the table immovable), until nothing overlaps
/// deeper than [`OVERLAP_TOLERANCE_M`]. Returns, per object of `ids`, the deepest overlap it
/// started with (and with what: `None` = the table), and how far it moved.
fn separate(world: &mut World, ids: &[super::ObjectId]) -> Result<Vec<Option<Overlap>>> {
    let mut out: Vec<Option<Overlap>> = vec![None; ids.len()];
    let index = |id: Option<super::ObjectId>| id.and_then(|id| ids.iter().position(|i| *i == id));
    for pass in 0..SEPARATION_PASSES {
        let overlaps = world.penetrations(OVERLAP_TOLERANCE_M)?;
        if overlaps.is_empty() {
            return Ok(out);
        }
        let mut delta = vec![Vector3::zeros(); ids.len()];
        for p in &overlaps {
            let (ia, ib) = (index(p.a), index(p.b));
            let push = p.normal * (p.depth + 1e-5);
            let mut note = |i: usize, other: Option<usize>| {
                let e = out[i].get_or_insert((0.0, other, Vector3::zeros()));
                if pass == 0 && p.depth > e.0 {
                    (e.0, e.1) = (p.depth, other);
                }
            };
            match (ia, ib) {
                (Some(i), None) => {
                    delta[i] += push;
                    note(i, None);
                }
                (None, Some(j)) => {
                    delta[j] -= push;
                    note(j, None);
                }
                (Some(i), Some(j)) => {
                    delta[i] += push / 2.0;
                    delta[j] -= push / 2.0;
                    note(i, Some(j));
                    note(j, Some(i));
                }
                (None, None) => {}
            }
        }
        for (i, d) in delta.iter().enumerate() {
            if d.norm() > 0.0 {
                world.translate(ids[i], *d)?;
                if let Some(e) = out[i].as_mut() {
                    e.2 += d;
                }
            }
        }
    }
    Err(Error::invalid(
        "arrangement",
        format!("objects still overlap after {SEPARATION_PASSES} separation passes"),
    ))
}

/// Adds an arrangement's objects at their listed poses, moves any that start inside the table
/// or inside another object out of it (position only: nothing gains velocity; each move is
/// reported, and with `scene.strict` an overlap deeper than `scene.strict_overlap_m` is an
/// error), then settles.
pub fn place_and_settle(
    world: &mut World,
    arrangement: &Arrangement,
    cfg: &Config,
) -> Result<SceneReport> {
    let start_tick = world.tick();
    let mut ids = Vec::with_capacity(arrangement.placements.len());
    for p in &arrangement.placements {
        ids.push(world.add(p.model.clone(), &p.pose, p.color)?);
    }
    let moved = separate(world, &ids)?;
    let mut corrections = Vec::new();
    for (i, m) in moved.iter().enumerate() {
        let Some((depth, other, d)) = m else {
            continue;
        };
        let p = &arrangement.placements[i];
        let against = other.map_or("table".to_string(), |j| {
            format!(
                "{} ({})",
                arrangement.placements[j].origin, arrangement.placements[j].model.name
            )
        });
        let c = Correction {
            origin: p.origin.clone(),
            name: p.model.name.clone(),
            depth_mm: depth * 1e3,
            against,
            moved_mm: [d.x * 1e3, d.y * 1e3, d.z * 1e3],
        };
        tracing::info!(origin = %c.origin, object = %c.name, depth_mm = c.depth_mm, against = %c.against, "moved out of an overlap before the settle");
        corrections.push(c);
    }
    if cfg.scene.strict {
        let deep: Vec<String> = corrections
            .iter()
            .filter(|c| c.depth_mm > cfg.scene.strict_overlap_m * 1e3)
            .map(|c| {
                format!(
                    "{} {} ({:.1} mm into {})",
                    c.origin, c.name, c.depth_mm, c.against
                )
            })
            .collect();
        if !deep.is_empty() {
            return Err(Error::invalid(
                "arrangement (--strict)",
                format!("objects start overlapping: {}", deep.join("; ")),
            ));
        }
    }
    let settle = world.settle()?;
    let mut r = report(
        world,
        cfg,
        arrangement.placements.len(),
        arrangement.skipped,
        settle,
        start_tick,
    )?;
    for (p, id) in arrangement.placements.iter().zip(&ids) {
        // An object that fell off the table is counted in `fallen`.
        let Ok(now) = world.pose(*id) else { continue };
        let d = now.translation.vector - p.pose.translation.vector;
        r.max_displacement_mm = r.max_displacement_mm.max(d.xy().norm() * 1e3);
        let angle = now.rotation.angle_to(&p.pose.rotation).to_degrees();
        r.max_rotation_deg = r.max_rotation_deg.max(angle);
    }
    r.corrections = corrections;
    Ok(r)
}

fn report(
    world: &World,
    cfg: &Config,
    objects: usize,
    skipped: usize,
    settle: Settle,
    start_tick: u64,
) -> Result<SceneReport> {
    let mut in_ws = 0;
    for (id, _) in world.objects() {
        let c = world.centre_of_mass(id)?;
        if cfg.workspace.contains_xy([c.x, c.y, c.z]) {
            in_ws += 1;
        }
    }
    let fallen = world
        .removals()
        .iter()
        .filter(|r| r.reason == super::world::RemovalReason::FellOffTheTable)
        .count();
    Ok(SceneReport {
        objects,
        objects_in_workspace: in_ws,
        skipped,
        fallen,
        settle_ticks: settle.ticks,
        settled: settle.settled,
        // tick × dt, rounded to the microsecond for display.
        sim_seconds: ((world.tick() - start_tick) as f64 * cfg.sim.dt_s * 1e6).round() / 1e6,
        state_hash: format!("{:016x}", world.state_hash()?),
        max_displacement_mm: 0.0,
        max_rotation_deg: 0.0,
        corrections: Vec::new(),
        redropped: 0,
    })
}

/// Loads an arrangement file, told apart by extension: `.json` (the project's format) or
/// `.txt` (VPG's test cases). Meshes resolve against `mesh_dir`.
pub fn load_arrangement(path: &Path, mesh_dir: &Path, cfg: &Config) -> Result<Arrangement> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let err = |line: usize, reason: String| Error::SceneFile {
        path: path.into(),
        line,
        reason,
    };
    if text.trim().is_empty() {
        return Err(err(1, "the file is empty".into()));
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("json") => load_json(path, &text, mesh_dir, cfg),
        Some("txt") => load_vpg(path, &text, mesh_dir, cfg),
        other => Err(err(
            0,
            format!("unknown arrangement extension {other:?}: use .json or .txt"),
        )),
    }
}

/// The mesh file's path, made absolute when it exists so a written scene reloads anywhere.
fn resolve_mesh(mesh: &Path, mesh_dir: &Path) -> PathBuf {
    let p = if mesh.is_absolute() {
        mesh.to_path_buf()
    } else {
        mesh_dir.join(mesh)
    };
    p.canonicalize().unwrap_or(p)
}

fn load_json(path: &Path, text: &str, mesh_dir: &Path, cfg: &Config) -> Result<Arrangement> {
    let file: SceneFile = serde_json::from_str(text).map_err(|e| Error::SceneFile {
        path: path.into(),
        line: e.line(),
        reason: e.to_string(),
    })?;
    let err = |i: usize, reason: String| Error::SceneFile {
        path: path.into(),
        line: 0,
        reason: format!("objects[{i}]: {reason}"),
    };
    if file.format != "pushgrasp-scene" || file.version != 1 {
        return Err(Error::SceneFile {
            path: path.into(),
            line: 0,
            reason: format!(
                "expected format \"pushgrasp-scene\" version 1, got {:?} version {}",
                file.format, file.version
            ),
        });
    }
    let mut arrangement = Arrangement {
        placements: Vec::new(),
        skipped: 0,
    };
    for (i, o) in file.objects.iter().enumerate() {
        let q = o.orientation;
        let qn = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
        if o.position.iter().chain(q.iter()).any(|v| !v.is_finite()) || (qn - 1.0).abs() > 1e-6 {
            return Err(err(
                i,
                "position must be finite and orientation a unit quaternion [x, y, z, w]".into(),
            ));
        }
        if o.color.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(err(i, "color components must be in [0, 1]".into()));
        }
        if !cfg.workspace.contains_placement(o.position) {
            arrangement.skipped += 1;
            continue;
        }
        let model = match (&o.kind, &o.mesh) {
            (Some(k), None) => {
                if o.scale != 1.0 || o.mass_kg.is_some() {
                    return Err(err(
                        i,
                        "scale and mass_kg apply to mesh objects only".into(),
                    ));
                }
                catalogue(k, &cfg.sim.hacd)
                    .unwrap_or_else(|| {
                        Err(Error::invalid(
                            "kind",
                            format!("unknown catalogue object '{k}'"),
                        ))
                    })
                    .map_err(|e| err(i, e.to_string()))?
            }
            (None, Some(m)) => {
                if !(o.scale.is_finite() && o.scale > 0.0) {
                    return Err(err(i, "scale must be > 0".into()));
                }
                let p = resolve_mesh(m, mesh_dir);
                Arc::new(
                    ObjectModel::from_obj(
                        &p,
                        o.scale,
                        o.mass_kg,
                        DEFAULT_MESH_DENSITY,
                        &cfg.sim.hacd,
                    )
                    .map_err(|e| err(i, e.to_string()))?,
                )
            }
            _ => return Err(err(i, "give exactly one of \"kind\" and \"mesh\"".into())),
        };
        arrangement.placements.push(Placement {
            model,
            pose: pose_of(o.position, q),
            color: o.color,
            origin: format!("objects[{i}]"),
        });
    }
    Ok(arrangement)
}

/// The frame V-REP gives an imported mesh, in the mesh's own axes (docs/decisions.md
/// "Scenes"): VPG's poses place that frame, not the OBJ's. V-REP aligns an imported shape with
/// its bounding box and takes, when exactly two of the box's extents agree (within 5 %), the
/// third — the odd — axis as the frame's z, by a cyclic turn of the axes. Read this way, every
/// block of VPG's shared cases rests on the table (within 1.1 mm) without overlapping its
/// neighbours; read with the OBJ's axes, the blocks whose odd axis is not z (meshes 0, 1, 2)
/// start 4–24 mm inside the table.
pub fn vrep_frame(mesh: &super::mesh::Mesh) -> Rotation3<f64> {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for v in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let e: Vec<f64> = (0..3).map(|k| hi[k] - lo[k]).collect();
    let same = |a: usize, b: usize| (e[a] - e[b]).abs() <= 0.05 * e[a].max(e[b]);
    let odd = match (same(0, 1), same(1, 2), same(0, 2)) {
        (false, true, false) => 0,
        (false, false, true) => 1,
        _ => 2,
    };
    // Rows: the frame's axes in mesh coordinates (v_frame = P · v_mesh), so a listed rotation
    // R places the mesh at R · P.
    let p = match odd {
        0 => nalgebra::Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0),
        1 => nalgebra::Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0),
        _ => nalgebra::Matrix3::identity(),
    };
    Rotation3::from_matrix_unchecked(p)
}

fn load_vpg(path: &Path, text: &str, mesh_dir: &Path, cfg: &Config) -> Result<Arrangement> {
    let mut arrangement = Arrangement {
        placements: Vec::new(),
        skipped: 0,
    };
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let err = |reason: String| Error::SceneFile {
            path: path.into(),
            line,
            reason,
        };
        let fields: Vec<&str> = raw.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != 10 {
            return Err(err(format!(
                "expected 10 fields `mesh.obj R G B x y z α β γ`, found {}",
                fields.len()
            )));
        }
        let mut v = [0.0f64; 9];
        for (k, f) in fields[1..].iter().enumerate() {
            v[k] = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(format!("field {} ('{f}') is not a finite number", k + 2)))?;
        }
        let color = [v[0] as f32, v[1] as f32, v[2] as f32];
        if color.iter().any(|c| !(0.0..=1.0).contains(c)) {
            return Err(err("colour components must be in [0, 1]".into()));
        }
        let position = [v[3], v[4], v[5]];
        // R = Rx(α)·Ry(β)·Rz(γ), as VPG's files are written.
        let r = Rotation3::from_axis_angle(&Vector3::x_axis(), v[6])
            * Rotation3::from_axis_angle(&Vector3::y_axis(), v[7])
            * Rotation3::from_axis_angle(&Vector3::z_axis(), v[8]);
        let mesh = Path::new(fields[0]);
        let file = resolve_mesh(mesh, mesh_dir);
        let model = if file.is_file() {
            Arc::new(
                ObjectModel::from_obj(&file, 1.0, None, DEFAULT_MESH_DENSITY, &cfg.sim.hacd)
                    .map_err(|e| err(e.to_string()))?,
            )
        } else {
            let stem = mesh
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default();
            match catalogue(stem, &cfg.sim.hacd) {
                Some(m) => m.map_err(|e| err(e.to_string()))?,
                None => {
                    return Err(err(format!(
                        "unknown mesh '{}': not in {} and not a catalogue name",
                        fields[0],
                        mesh_dir.display()
                    )))
                }
            }
        };
        if !cfg.workspace.contains_placement(position) {
            arrangement.skipped += 1;
            continue;
        }
        let pose = Isometry3::from_parts(
            Translation3::new(position[0], position[1], position[2]),
            UnitQuaternion::from_rotation_matrix(&(r * vrep_frame(&model.mesh))),
        );
        arrangement.placements.push(Placement {
            model,
            pose,
            color,
            origin: format!("line {line}"),
        });
    }
    if arrangement.placements.is_empty() && arrangement.skipped == 0 {
        return Err(Error::SceneFile {
            path: path.into(),
            line: 1,
            reason: "no objects".into(),
        });
    }
    Ok(arrangement)
}

/// The world's objects in the project's format (poses of each object's origin).
pub fn scene_file(world: &World) -> Result<SceneFile> {
    let mut objects = Vec::new();
    for (id, o) in world.objects() {
        let pose = world.pose(id)?;
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        let (kind, mesh, scale, mass_kg) = match &o.model.source {
            Source::Catalogue => (Some(o.model.name.clone()), None, 1.0, None),
            Source::Mesh { path, scale, mass } => (None, Some(path.clone()), *scale, *mass),
        };
        objects.push(ObjectSpec {
            kind,
            mesh,
            scale,
            mass_kg,
            color: o.color,
            position: [t.x, t.y, t.z],
            orientation: [q.i, q.j, q.k, q.w],
        });
    }
    Ok(SceneFile {
        format: "pushgrasp-scene".into(),
        version: 1,
        objects,
    })
}

/// Writes the world's objects to `path` in the project's format.
pub fn write_scene(world: &World, path: &Path) -> Result<()> {
    let file = scene_file(world)?;
    let text =
        serde_json::to_string_pretty(&file).map_err(|e| Error::invalid("scene", e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
}
