//! Perception: rendered depth against geometry, back-projection, heightmap footprints,
//! normals, scene change, determinism and bad input.

use nalgebra::{Isometry3, Vector3};
use pushgrasp::config::{Config, Workspace};
use pushgrasp::perception::camera::{Camera, Intrinsics};
use pushgrasp::perception::change::ChangeTest;
use pushgrasp::perception::cloud::Cloud;
use pushgrasp::perception::heightmap::Heightmap;
use pushgrasp::perception::{self, images, raster};
use pushgrasp::rng::Seeds;
use pushgrasp::sim::objects::ObjectModel;
use pushgrasp::sim::{scene, ShapeSet, World};
use std::sync::Arc;

const GREY: [f32; 3] = [0.5, 0.5, 0.5];

fn lone(model: ObjectModel, pose: Isometry3<f64>) -> World {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    world.add(Arc::new(model), &pose, GREY).unwrap();
    world
}

fn cube_world() -> World {
    lone(
        ObjectModel::cuboid("cube5", 0.05, 0.05, 0.05, 0.075),
        Isometry3::translation(-0.5, 0.0, 0.025),
    )
}

#[test]
fn a_lone_cube_renders_at_its_true_depth_and_footprint() {
    let cfg = Config::default();
    let world = cube_world();
    let cam = Camera::paper_default();
    let img = raster::render(&cam, &raster::world_items(&world).unwrap());
    let top = [-0.5, 0.0, 0.05];
    let (u, v, z) = cam.project(top).unwrap();
    let d = img.depth[v as usize * img.width + u as usize] as f64;
    // The pixel centre is within half a pixel of the exact projection; the face is flat there.
    assert!((d - z).abs() < 0.001, "depth {d} vs camera z {z}");
    let obs = perception::observe(&world, &[cam], &cfg, &Seeds::new(0)).unwrap();
    let hm = &obs.heightmap;
    assert_eq!((hm.rows, hm.cols), (224, 224));
    let on_top: Vec<(usize, usize)> = (0..hm.rows)
        .flat_map(|r| (0..hm.cols).map(move |c| (r, c)))
        .filter(|&(r, c)| (hm.heights[r * hm.cols + c] - 0.05).abs() <= 0.002)
        .collect();
    let rows =
        on_top.iter().map(|p| p.0).max().unwrap() - on_top.iter().map(|p| p.0).min().unwrap() + 1;
    let cols =
        on_top.iter().map(|p| p.1).max().unwrap() - on_top.iter().map(|p| p.1).min().unwrap() + 1;
    assert!(
        (24..=26).contains(&rows) && (24..=26).contains(&cols),
        "footprint {rows} × {cols}"
    );
    assert!(
        (on_top.len() as i64 - 625).abs() <= 51,
        "{} pixels at 5 cm",
        on_top.len()
    );
    // The table reads as (almost) zero height.
    let [x, y] = hm.world_of(10, 10);
    assert!(x < -0.7 && y < -0.2);
    assert!(hm.heights[10 * hm.cols + 10].abs() < 0.001);
}

#[test]
fn back_projection_round_trips_over_the_image() {
    let cam = Camera::paper_default();
    let k = cam.intrinsics;
    for v in (0..k.height).step_by(37) {
        for u in (0..k.width).step_by(41) {
            for depth in [0.3, 0.72, 2.0] {
                let (uc, vc) = (u as f64 + 0.5, v as f64 + 0.5);
                let w = cam.back_project(uc, vc, depth);
                let (u2, v2, z2) = cam.project(w).unwrap();
                let back = cam.back_project(u2, v2, z2);
                let err = (Vector3::from(back) - Vector3::from(w)).norm();
                assert!(
                    err < 1e-3
                        && (u2 - uc).abs() < 1e-6
                        && (v2 - vc).abs() < 1e-6
                        && (z2 - depth).abs() < 1e-9
                );
            }
        }
    }
    // And from the world: a point on the table projects and comes back.
    let p = [-0.6, 0.1, 0.0];
    let (u, v, z) = cam.project(p).unwrap();
    assert!((Vector3::from(cam.back_project(u, v, z)) - Vector3::from(p)).norm() < 1e-9);
}

fn normals_near(
    world: &World,
    select: impl Fn(&[f32; 3]) -> bool,
    check: impl Fn(&[f32; 3], &[f32; 3]) -> f64,
) {
    let cfg = Config::default();
    let cam = Camera::paper_default();
    let obs = perception::observe(world, &[cam], &cfg, &Seeds::new(0)).unwrap();
    let view = cam.eye().map(|v| v as f32);
    let cloud = obs.cloud.voxel_filter(0.003).unwrap();
    let radius = cloud.normals(0.01, view, 2).unwrap();
    let organised = &obs.camera_clouds[0];
    let integral = organised.integral_normals(view, 0.02, 10.0).unwrap();
    for (name, points, normals) in [
        ("radius", &cloud.points, &radius.normals),
        ("integral", &organised.points, &integral.normals),
    ] {
        let mut n_checked = 0;
        for (p, n) in points.iter().zip(normals.iter()) {
            if !p[0].is_finite() || !n[0].is_finite() || !select(p) {
                continue;
            }
            let angle = check(p, n);
            assert!(
                angle < 5.0,
                "{name} normal {n:?} at {p:?} is {angle:.1}° off"
            );
            n_checked += 1;
        }
        assert!(n_checked > 20, "{name}: only {n_checked} normals checked");
    }
}

fn angle_deg(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    a.normalize()
        .dot(&b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn normals_follow_a_cube_face_and_a_cylinder_radially() {
    // Cube: points of the top face, away from its edges (a neighbourhood must fit inside).
    let world = cube_world();
    normals_near(
        &world,
        |p| (p[2] - 0.05).abs() < 0.001 && (p[0] + 0.5).abs() < 0.012 && p[1].abs() < 0.012,
        |_, n| {
            angle_deg(
                Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64),
                Vector3::z(),
            )
        },
    );
    // Cylinder standing at (−0.5, 0): points on its side wall at mid-height.
    let world = lone(
        ObjectModel::cylinder("can", 0.04, 0.1, 0.3),
        Isometry3::translation(-0.5, 0.0, 0.05),
    );
    normals_near(
        &world,
        |p| {
            // Facing the camera (which is toward +x): within 45° of the view, not at the
            // silhouette where a neighbourhood is one-sided.
            let r = ((p[0] + 0.5).powi(2) + p[1].powi(2)).sqrt();
            (r - 0.04).abs() < 0.002 && (p[2] - 0.05).abs() < 0.02 && p[0] + 0.5 > 0.028
        },
        |p, n| {
            let radial = Vector3::new(p[0] as f64 + 0.5, p[1] as f64, 0.0);
            angle_deg(Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64), radial)
        },
    );
}

#[test]
fn a_10cm_push_is_a_change_and_an_unchanged_scene_is_not() {
    let cfg = Config::default();
    let cam = Camera::paper_default();
    let mut world = World::new(&cfg.sim).unwrap();
    let block = world
        .add(
            scene::model("cuboid", &cfg).unwrap(),
            &Isometry3::translation(-0.55, 0.0, 0.02),
            GREY,
        )
        .unwrap();
    world.settle().unwrap();
    let seeds = Seeds::new(0);
    let look = |world: &World| {
        perception::observe(world, &[cam], &cfg, &seeds)
            .unwrap()
            .heightmap
    };
    let test = ChangeTest::default();
    let compare = |a: &Heightmap, b: &Heightmap| {
        test.compare(&a.filled(0.0), &b.filled(0.0), a.rows, a.cols)
            .unwrap()
    };
    let before = look(&world);
    let unchanged = compare(&before, &look(&world));
    assert_eq!(unchanged.changed_pixels, 0);
    assert!(!unchanged.changed);
    // Move the block 10 cm along +x, as a push would.
    let pose = world.pose(block).unwrap();
    world
        .remove(block, pushgrasp::sim::world::RemovalReason::TakenOut)
        .unwrap();
    let moved = world
        .add(
            scene::model("cuboid", &cfg).unwrap(),
            &(Isometry3::translation(0.1, 0.0, 0.0) * pose),
            GREY,
        )
        .unwrap();
    world.settle().unwrap();
    let after = look(&world);
    let pushed = compare(&before, &after);
    assert!(pushed.changed, "{pushed:?}");
    let dir = tempfile::tempdir().unwrap();
    let mask = test
        .mask(
            &before.filled(0.0),
            &after.filled(0.0),
            before.rows,
            before.cols,
        )
        .unwrap();
    let path = dir.path().join("change.png");
    images::write_mask(&mask, before.cols, before.rows, &path).unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() > 0);
    // The block's footprint moved and did not vanish; taking the block away takes all of it.
    let footprint = |h: &Heightmap| {
        h.filled(0.0)
            .iter()
            .filter(|&&v| v > test.min_delta_m)
            .count() as u64
    };
    assert!(footprint(&before) > 100, "{}", footprint(&before));
    assert!(
        pushed.vanished_pixels * 10 < footprint(&before),
        "{pushed:?}, footprint {}",
        footprint(&before)
    );
    world
        .remove(moved, pushgrasp::sim::world::RemovalReason::TakenOut)
        .unwrap();
    let empty = look(&world);
    let gone = compare(&after, &empty);
    assert_eq!(gone.vanished_pixels, footprint(&after));
    assert_eq!(footprint(&empty), 0);
}

#[test]
fn two_renders_of_the_same_scene_are_bitwise_equal_and_files_are_written() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    scene::random_clutter(&mut world, ShapeSet::Test, 10, &Seeds::new(2), &cfg).unwrap();
    let cam = Camera::paper_default();
    let a = perception::observe(&world, &[cam], &cfg, &Seeds::new(0)).unwrap();
    let b = perception::observe(&world, &[cam], &cfg, &Seeds::new(0)).unwrap();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.images[0].depth), bits(&b.images[0].depth));
    assert_eq!(a.images[0].rgb, b.images[0].rgb);
    assert_eq!(bits(&a.heightmap.heights), bits(&b.heightmap.heights));
    // PCD round trip keeps points and colours.
    let dir = tempfile::tempdir().unwrap();
    let pcd = dir.path().join("cloud.pcd");
    a.cloud.write_pcd(&pcd).unwrap();
    let back = Cloud::read_pcd(&pcd).unwrap();
    assert_eq!(back.points, a.cloud.points);
    assert_eq!(back.colors, a.cloud.colors);
    images::write_rgb(&a.images[0], &dir.path().join("rgb.png")).unwrap();
    images::write_depth(&a.images[0], &dir.path().join("depth.png")).unwrap();
    let depth = image::open(dir.path().join("depth.png"))
        .unwrap()
        .into_luma16();
    let (u, v) = (320u32, 240u32);
    let mm = depth.get_pixel(u, v)[0] as f32;
    assert!((mm - a.images[0].depth[(v * 640 + u) as usize] * 1000.0).abs() <= 0.5);
    // Depth noise is seeded: same seed same noise, different seeds differ.
    let mut noisy_cfg = cfg.clone();
    noisy_cfg.perception.cameras[0].noise_sigma0_m = 0.001;
    let cams = perception::cameras(&noisy_cfg.perception).unwrap();
    let n1 = perception::observe(&world, &cams, &noisy_cfg, &Seeds::new(4)).unwrap();
    let n2 = perception::observe(&world, &cams, &noisy_cfg, &Seeds::new(4)).unwrap();
    let n3 = perception::observe(&world, &cams, &noisy_cfg, &Seeds::new(5)).unwrap();
    assert_eq!(bits(&n1.images[0].depth), bits(&n2.images[0].depth));
    assert_ne!(bits(&n1.images[0].depth), bits(&n3.images[0].depth));
    assert_ne!(bits(&n1.images[0].depth), bits(&a.images[0].depth));
}

#[test]
fn several_cameras_fuse_into_one_heightmap() {
    let cfg = Config::default();
    let world = cube_world();
    let mut two = cfg.perception.clone();
    let mut side = two.cameras[0];
    side.eye = [-0.5, -0.6, 0.4];
    two.cameras.push(side);
    let cams = perception::cameras(&two).unwrap();
    let one = perception::observe(&world, &cams[..1], &cfg, &Seeds::new(0)).unwrap();
    let both = perception::observe(&world, &cams, &cfg, &Seeds::new(0)).unwrap();
    assert_eq!(both.images.len(), cams.len());
    assert!(both.cloud.len() > one.cloud.len());
    assert!(
        both.heightmap.empty_pixels() < one.heightmap.empty_pixels(),
        "a second view fills occlusion shadows"
    );
}

#[test]
fn bad_input_gives_errors_or_empty_results_never_a_panic() {
    let cfg = Config::default();
    let world = cube_world();
    // A camera looking at the sky sees nothing.
    let sky = Camera::look_at(
        Intrinsics::paper(),
        [-0.5, 0.0, 0.5],
        [-0.5, 0.0, 2.0],
        [1.0, 0.0, 0.0],
    )
    .unwrap();
    let obs = perception::observe(&world, &[sky], &cfg, &Seeds::new(0)).unwrap();
    assert!(obs.images[0].depth.iter().all(|d| *d == 0.0));
    assert!(obs.cloud.is_empty());
    assert_eq!(obs.heightmap.empty_pixels(), 224 * 224);
    // Empty clouds: empty results.
    let empty = Cloud::default();
    assert!(empty.voxel_filter(0.003).unwrap().is_empty());
    assert!(empty.normals(0.01, [0.0; 3], 2).unwrap().normals.is_empty());
    assert!(empty.remove_outliers(10, 1.0).unwrap().is_empty());
    assert!(
        empty.integral_normals([0.0; 3], 0.02, 10.0).is_err(),
        "not organised"
    );
    // Malformed PCD files name the file.
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in [
        ("garbage.pcd", "this is not a point cloud\n"),
        ("truncated.pcd", "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n0 0 0\n1 1\n"),
        ("noxyz.pcd", "VERSION .7\nFIELDS a b\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n0 0\n"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = Cloud::read_pcd(&path).unwrap_err().to_string();
        assert!(e.contains(name) && e.starts_with("PCD "), "{e}");
    }
    assert!(Cloud::read_pcd(&dir.path().join("missing.pcd")).is_err());
    // Bad camera and heightmap parameters are errors.
    let mut bad = Intrinsics::paper();
    bad.far = 0.001;
    assert!(Camera::look_at(bad, [0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]).is_err());
    assert!(Heightmap::from_clouds(&[], &Workspace::default(), 0.0).is_err());
    let e = Config::from_toml("[[perception.cameras]]\nfov_deg = 0\n", "cams.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("perception.cameras[0].fov_deg"), "{e}");
}

#[test]
fn the_shared_bench_cloud_loads() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/bench-data/tabletop-10.pcd");
    if !path.exists() {
        eprintln!("skipping: {} not present", path.display());
        return;
    }
    let cloud = Cloud::read_pcd(&path).unwrap();
    assert_eq!(cloud.len(), 14917);
    assert!(cloud.colors.is_empty() && cloud.organised.is_none());
}

#[test]
fn an_observation_does_not_depend_on_the_threads_and_fuses_the_cropped_views() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    scene::random_clutter(&mut world, ShapeSet::Test, 10, &Seeds::new(3), &cfg).unwrap();
    // Three cameras, each with depth noise (drawn in camera order from one stream).
    let mut three = cfg.perception.clone();
    let mut side = three.cameras[0];
    side.eye = [-0.5, -0.6, 0.4];
    three.cameras.push(side);
    side.eye = [-0.9, 0.3, 0.5];
    three.cameras.push(side);
    for c in &mut three.cameras {
        c.noise_sigma0_m = 0.001;
    }
    let cams = perception::cameras(&three).unwrap();
    let observe = |threads| {
        let cfg = Config {
            threads,
            ..cfg.clone()
        };
        perception::observe(&world, &cams, &cfg, &Seeds::new(6)).unwrap()
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let points = |c: &Cloud| {
        c.points
            .iter()
            .flatten()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    let one = observe(1);
    for threads in [2, 3] {
        let other = observe(threads);
        for (a, b) in one.images.iter().zip(&other.images) {
            assert_eq!(bits(&a.depth), bits(&b.depth), "{threads} threads");
            assert_eq!(a.rgb, b.rgb);
        }
        for (a, b) in one.camera_clouds.iter().zip(&other.camera_clouds) {
            assert_eq!(points(a), points(b));
        }
        assert_eq!(points(&one.cloud), points(&other.cloud));
        assert_eq!(bits(&one.heightmap.heights), bits(&other.heightmap.heights));
    }
    // Each view is its camera's cloud cropped and without the table; the fused cloud is all
    // cameras fused, then cropped and the table removed.
    let clearance = cfg.perception.table_clearance_m as f32;
    for (view, cloud) in one.views.iter().zip(&one.camera_clouds) {
        let cropped = cloud.crop(&cfg.workspace).remove_table(clearance);
        assert_eq!(points(view), points(&cropped));
        assert_eq!(view.colors, cropped.colors);
        assert!(!view.is_empty());
    }
    let refs: Vec<&Cloud> = one.camera_clouds.iter().collect();
    let fused = Cloud::fuse(&refs)
        .crop(&cfg.workspace)
        .remove_table(clearance);
    assert_eq!(points(&one.cloud), points(&fused));
    assert_eq!(one.cloud.colors, fused.colors);
}
