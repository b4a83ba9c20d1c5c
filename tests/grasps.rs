//! 6-DoF grasp candidates on rendered scenes and clouds: existence, collision-freedom,
//! antipodal contacts, face-perpendicular closing on boxes, side grasps on a plate, determinism
//! across thread counts, and bad clouds.

use nalgebra::{Isometry3, Point3, Vector3};
use pushgrasp::config::Config;
use pushgrasp::grasp::{generate, generate_views, GraspCandidate, GraspSearch, View};
use pushgrasp::perception::{self, cloud::Cloud};
use pushgrasp::plant::robot_setup;
use pushgrasp::rng::Seeds;
use pushgrasp::sim::objects::{catalogue, ObjectModel};
use pushgrasp::sim::World;
use std::sync::Arc;

/// Every camera's workspace cloud and viewpoint, and all of them fused.
fn observe(world: &World, cfg: &Config) -> (Vec<(Cloud, [f32; 3])>, Cloud) {
    let cams = perception::cameras(&cfg.perception).unwrap();
    let obs = perception::observe(world, &cams, cfg, &Seeds::new(0)).unwrap();
    let views = pushgrasp::grasp::observation_views(&obs)
        .into_iter()
        .map(|(c, vp)| (c.clone(), vp))
        .collect();
    (views, obs.cloud)
}

fn views(v: &[(Cloud, [f32; 3])]) -> Vec<View<'_>> {
    v.iter()
        .map(|(c, vp)| View {
            curvature: None,
            cloud: c,
            normals: None,
            viewpoint: *vp,
        })
        .collect()
}

fn lone(model: ObjectModel, pose: Isometry3<f64>) -> World {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    world.add(Arc::new(model), &pose, [0.6, 0.6, 0.6]).unwrap();
    world.settle().unwrap();
    world
}

/// `n` test-set objects dropped and settled with master seed `seed`.
fn clutter(n: usize, seed: u64) -> World {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    pushgrasp::sim::scene::random_clutter(
        &mut world,
        pushgrasp::sim::ShapeSet::Test,
        n,
        &Seeds::new(seed),
        &cfg,
    )
    .unwrap();
    world
}

/// 30 seeded test-set objects as the search reads them: the fused observation cloud and its
/// normals (the search over them reads exactly these points).
fn dense_clutter_cloud(s: &GraspSearch) -> (Config, Cloud, Vec<[f32; 3]>) {
    let cfg = Config::default();
    let world = clutter(30, 2);
    let cams = perception::cameras(&cfg.perception).unwrap();
    let obs = perception::observe(&world, &cams, &cfg, &Seeds::new(0)).unwrap();
    let (cloud, normals) = pushgrasp::grasp::observation_cloud(&obs, s).unwrap();
    (cfg, cloud, normals.normals)
}

/// The search with `s` over a fused cloud and its normals: (hands, kept, report).
fn search_fused(
    cfg: &Config,
    cloud: &Cloud,
    normals: &[[f32; 3]],
    s: &GraspSearch,
) -> (
    Vec<GraspCandidate>,
    Vec<GraspCandidate>,
    pushgrasp::grasp::SearchReport,
) {
    generate(
        cloud,
        Some(normals),
        [0.0, 0.0, 1.0],
        &cfg.workspace,
        None,
        s,
        &Seeds::new(3),
    )
    .unwrap()
}

/// Re-checks a candidate against the (voxelised) cloud: no point inside a finger or the base,
/// and points between the fingers on both sides of the grasp centre.
fn check_candidate(g: &GraspCandidate, cloud: &[[f32; 3]], s: &GraspSearch) {
    let h = &s.hand;
    let inv = g.pose.inverse();
    let (x1, x0) = (h.centre_from_tip, h.centre_from_tip - h.depth);
    let o = g.hand_offset;
    let (l0, l1) = (
        o - h.outer_diameter / 2.0,
        o - h.outer_diameter / 2.0 + h.finger_width,
    );
    let (r0, r1) = (
        o + h.outer_diameter / 2.0 - h.finger_width,
        o + h.outer_diameter / 2.0,
    );
    let (mut below, mut above) = (0, 0);
    for p in cloud {
        let q = inv * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        if q.z.abs() > h.height / 2.0 {
            continue;
        }
        if q.x >= x0 && q.x <= x1 {
            let in_finger =
                (q.y >= l0 + 1e-6 && q.y <= l1 - 1e-6) || (q.y >= r0 + 1e-6 && q.y <= r1 - 1e-6);
            assert!(!in_finger, "a cloud point inside a finger: {q:?} (fingers [{l0:.3},{l1:.3}] [{r0:.3},{r1:.3}])");
            if q.y > l1 && q.y < r0 {
                if q.y < 0.0 {
                    below += 1;
                } else {
                    above += 1;
                }
            }
        }
    }
    assert!(
        below > 0 && above > 0,
        "closing region one-sided: {below} / {above}"
    );
    assert!(g.contacts.0 >= s.min_contacts && g.contacts.1 >= s.min_contacts);
}

/// The search with antipodal hands alone (these tests check the antipodal geometry).
fn search() -> GraspSearch {
    GraspSearch {
        antipodal_only: true,
        ..GraspSearch::default()
    }
}

#[test]
fn lone_box_and_cylinder_get_collision_free_antipodal_grasps() {
    let cfg = Config::default();
    let s = search();
    let (_, kin) = robot_setup(&cfg).unwrap();
    let yaw = 0.4f64;
    let box_pose = Isometry3::from_parts(
        nalgebra::Translation3::new(-0.5, 0.02, 0.03),
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    );
    for (name, world, is_box) in [
        (
            "box",
            lone(ObjectModel::cuboid("box", 0.06, 0.04, 0.06, 0.1), box_pose),
            true,
        ),
        (
            "cylinder",
            lone(
                ObjectModel::cylinder("can", 0.025, 0.08, 0.1),
                Isometry3::translation(-0.5, 0.0, 0.04),
            ),
            false,
        ),
    ] {
        let (vs, fused) = observe(&world, &cfg);
        let (hands, kept, rep) =
            generate_views(&views(&vs), &cfg.workspace, Some(&kin), &s, &Seeds::new(1)).unwrap();
        assert!(!hands.is_empty() && !kept.is_empty(), "{name}: {rep:?}");
        let voxel = fused.voxel_filter(s.voxel as f32).unwrap();
        for g in &kept {
            check_candidate(g, &voxel.points, &s);
            let f = g.features(cfg.workspace.centre());
            assert_eq!(f.len(), 15);
            assert!(f.iter().all(|v| v.is_finite()));
        }
        if is_box {
            // Closing across a pair of faces: every one of the ten best candidates (by antipodal
            // quality) and most of the rest (edge points carry blended normals).
            let pose = world.pose(pushgrasp::sim::ObjectId(0)).unwrap();
            let across = |g: &GraspCandidate| {
                let c = g.closing();
                (0..3)
                    .map(|k| (pose.rotation * Vector3::ith(k, 1.0)).dot(&c).abs())
                    .fold(0.0, f64::max)
                    > 10f64.to_radians().cos()
            };
            let mut by_quality: Vec<&GraspCandidate> = kept.iter().collect();
            by_quality.sort_by(|a, b| b.quality.total_cmp(&a.quality));
            for g in by_quality.iter().take(10) {
                assert!(
                    across(g),
                    "{name}: closing {:?} not across a pair of faces (quality {})",
                    g.closing().as_slice(),
                    g.quality
                );
            }
            let share = kept.iter().filter(|g| across(g)).count() as f64 / kept.len() as f64;
            eprintln!(
                "{name}: {} kept, {:.0} % across a pair of faces",
                kept.len(),
                share * 100.0
            );
            assert!(
                share >= 0.8,
                "{name}: only {:.0} % of grasps close across a pair of faces",
                share * 100.0
            );
        }
    }
}

#[test]
fn a_plate_on_top_of_another_object_gets_side_candidates() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    world
        .add(
            Arc::new(ObjectModel::cuboid("block", 0.08, 0.08, 0.05, 0.3)),
            &Isometry3::translation(-0.45, -0.1, 0.025),
            [0.3, 0.3, 0.8],
        )
        .unwrap();
    world
        .add(
            catalogue("029_plate", &cfg.sim.hacd).unwrap().unwrap(),
            &Isometry3::translation(-0.45, -0.1, 0.052),
            [0.9, 0.9, 0.9],
        )
        .unwrap();
    world.settle().unwrap();
    let (vs, _) = observe(&world, &cfg);
    // Collision-free hands: the plate's underside is hidden from every camera above the table,
    // so its rim cannot pass the two-sided antipodal test from this cloud.
    let (hands, _, rep) =
        generate_views(&views(&vs), &cfg.workspace, None, &search(), &Seeds::new(2)).unwrap();
    let side: Vec<_> = hands
        .iter()
        .filter(|g| g.approach().z.abs() < 30f64.to_radians().sin())
        .collect();
    assert!(
        !side.is_empty(),
        "no side candidates among {} ({rep:?})",
        hands.len()
    );
    // ... and some of them are on the plate's rim (far from the block under it).
    assert!(side.iter().any(|g| {
        let t = g.pose.translation.vector;
        ((t.x + 0.45).powi(2) + (t.y + 0.1).powi(2)).sqrt() > 0.09 && t.z > 0.05
    }));
}

#[test]
fn same_seed_same_candidates_with_one_and_two_threads() {
    let cfg = Config::default();
    let world = clutter(10, 4);
    let (vs, _) = observe(&world, &cfg);
    let run = |threads| {
        generate_views(
            &views(&vs),
            &cfg.workspace,
            None,
            &GraspSearch {
                threads,
                ..search()
            },
            &Seeds::new(9),
        )
        .unwrap()
    };
    let (h1, k1, _) = run(1);
    let (h2, k2, _) = run(2);
    assert!(!h1.is_empty());
    let bits = |v: &[GraspCandidate]| {
        v.iter()
            .map(|g| {
                (
                    g.pose.translation.vector.map(f64::to_bits),
                    g.pose.rotation.coords.map(f64::to_bits),
                    g.width.to_bits(),
                    g.quality.to_bits(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&h1), bits(&h2));
    assert_eq!(bits(&k1), bits(&k2));
    let (h3, _, _) = generate_views(
        &views(&vs),
        &cfg.workspace,
        None,
        &search(),
        &Seeds::new(10),
    )
    .unwrap();
    assert_ne!(bits(&h1), bits(&h3), "another seed samples other points");
}

/// Cloud points inside a hand's fingers or its base (the search's own geometry, its hand frame:
/// fingers x ∈ [tip − depth, tip], the base 1 cm behind them across the whole aperture), with
/// a hair of tolerance at the faces.
fn points_in_hand(g: &GraspCandidate, cloud: &[[f32; 3]], s: &GraspSearch) -> usize {
    let h = &s.hand;
    let inv = g.pose.inverse();
    let (x1, x0) = (h.centre_from_tip, h.centre_from_tip - h.depth);
    let xb = x0 - 0.01;
    let o = g.hand_offset;
    let (l0, r1) = (o - h.outer_diameter / 2.0, o + h.outer_diameter / 2.0);
    let (l1, r0) = (l0 + h.finger_width, r1 - h.finger_width);
    let e = 1e-6;
    cloud
        .iter()
        .filter(|p| {
            let q = inv * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if q.z.abs() > h.height / 2.0 - e {
                return false;
            }
            let finger = q.x >= x0 + e
                && q.x <= x1 - e
                && ((q.y >= l0 + e && q.y <= l1 - e) || (q.y >= r0 + e && q.y <= r1 - e));
            let base = q.x >= xb + e && q.x < x0 - e && q.y >= l0 + e && q.y <= r1 - e;
            finger || base
        })
        .count()
}

#[test]
fn every_hand_in_dense_clutter_is_free_of_every_point() {
    // 30 objects: neighbours up to a whole aperture beyond the sample on either side (a hand
    // placed off-centre), the case a search that looks only half an aperture around its sample
    // gets wrong.
    let s = GraspSearch {
        samples: 300,
        ..GraspSearch::default()
    };
    let (cfg, cloud, normals) = dense_clutter_cloud(&s);
    let (hands, _, rep) = search_fused(&cfg, &cloud, &normals, &s);
    assert!(hands.len() > 500, "{rep:?}");
    let colliding: Vec<usize> = hands
        .iter()
        .map(|g| points_in_hand(g, &cloud.points, &s))
        .filter(|&n| n > 0)
        .collect();
    assert!(
        colliding.is_empty(),
        "{} of {} hands hold cloud points in a finger or the base (the most: {:?})",
        colliding.len(),
        hands.len(),
        colliding.iter().max()
    );
}

#[test]
fn empty_nan_and_normal_less_clouds_are_handled() {
    let cfg = Config::default();
    let s = search();
    let vp = [-0.1f32, 0.0, 0.6];
    let (h, k, _) = generate(
        &Cloud::default(),
        None,
        vp,
        &cfg.workspace,
        None,
        &s,
        &Seeds::new(0),
    )
    .unwrap();
    assert!(h.is_empty() && k.is_empty());
    let nan = Cloud::from_points(vec![[f32::NAN; 3]; 100]);
    let (h, _, _) = generate(&nan, None, vp, &cfg.workspace, None, &s, &Seeds::new(0)).unwrap();
    assert!(h.is_empty());
    // A PCD without normals: estimated. With all-NaN normals: an error naming the cause.
    let world = lone(
        ObjectModel::cuboid("box", 0.05, 0.05, 0.05, 0.1),
        Isometry3::translation(-0.5, 0.0, 0.025),
    );
    let (vs, _) = observe(&world, &cfg);
    let (cloud, vp) = (&vs[0].0, vs[0].1);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("box.pcd");
    cloud.write_pcd(&path).unwrap();
    let (back, normals) = Cloud::read_pcd_with_normals(&path).unwrap();
    assert!(normals.is_none());
    let (h, _, rep) = generate(&back, None, vp, &cfg.workspace, None, &s, &Seeds::new(0)).unwrap();
    assert!(!h.is_empty() && !rep.normals_given);
    let header = format!("VERSION .7\nFIELDS x y z normal_x normal_y normal_z\nSIZE 4 4 4 4 4 4\nTYPE F F F F F F\nCOUNT 1 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n", n = back.points.len());
    let body: String = back
        .points
        .iter()
        .map(|p| format!("{} {} {} nan nan nan\n", p[0], p[1], p[2]))
        .collect();
    let bad = dir.path().join("nan_normals.pcd");
    std::fs::write(&bad, header + &body).unwrap();
    let (c, n) = Cloud::read_pcd_with_normals(&bad).unwrap();
    let e = generate(
        &c,
        n.as_deref(),
        vp,
        &cfg.workspace,
        None,
        &s,
        &Seeds::new(0),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("NaN"), "{e}");
}

#[test]
fn a_rendered_cloud_round_trips_into_grasps_with_its_viewpoint() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_pushgrasp");
    let run = |args: &[&str]| {
        let out = std::process::Command::new(bin).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        serde_json::from_str::<serde_json::Value>(text.lines().last().unwrap()).unwrap()
    };
    let out = dir.path().to_str().unwrap();
    run(&[
        "render",
        "--set",
        "train",
        "--objects",
        "3",
        "--seed",
        "2",
        "--out",
        out,
        "--json",
    ]);
    let cams: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("cameras.json")).unwrap())
            .unwrap();
    assert_eq!(cams.as_array().unwrap().len(), 2);
    assert!(cams[0]["fx"].as_f64().unwrap() > 0.0);
    assert_eq!(cams[0]["pose"]["position"][2], 0.6);
    // One camera's cloud, no --viewpoint: the PCD's VIEWPOINT (the camera's position) orients
    // the normals.
    let pcd = dir.path().join("cloud_cam0.pcd");
    let g = run(&["grasps", "--cloud", pcd.to_str().unwrap(), "--json"]);
    assert!(g["candidates"].as_u64().unwrap() > 0, "{g}");
    // The fused cloud with its normals reproduces the in-scene search within 10 % (with GPG's
    // 1000 samples: the counts of two searches over differently sampled points differ by
    // their sampling noise too, which the default 300 would let reach the 10 %).
    let fused = dir.path().join("cloud.pcd");
    let f = run(&[
        "grasps",
        "--cloud",
        fused.to_str().unwrap(),
        "--samples",
        "1000",
        "--json",
    ]);
    let s = run(&[
        "grasps",
        "--set",
        "train",
        "--objects",
        "3",
        "--seed",
        "2",
        "--ik",
        "false",
        "--samples",
        "1000",
        "--json",
    ]);
    for k in ["candidates", "antipodal"] {
        let (a, b) = (f[k].as_f64().unwrap(), s[k].as_f64().unwrap());
        assert!(
            b > 0.0 && (a - b).abs() <= 0.1 * b,
            "{k}: file {a}, scene {b}"
        );
    }
}

/// Cloud points a hand's body meets, counted over every point: the palm (depth × width ×
/// height behind the fingers) at the grasp and swept back along the approach to the pre-grasp,
/// and the fingers, opened 1 cm beyond the grasp's width on each side, on the way in.
fn points_on_the_way_in(g: &GraspCandidate, cloud: &[[f32; 3]], s: &GraspSearch) -> usize {
    let h = &s.hand;
    let inv = g.pose.inverse();
    let base = h.centre_from_tip - h.depth;
    let [pd, pw, ph] = h.palm;
    let (f_in, f_out) = (g.width / 2.0 + 0.01, g.width / 2.0 + 0.01 + h.finger_width);
    cloud
        .iter()
        .filter(|p| {
            let l = inv * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let (x, y, z) = (l.x, l.y.abs(), l.z.abs());
            let palm = x >= base - pd - s.pregrasp && x < base && y <= pw / 2.0 && z <= ph / 2.0;
            let finger = x >= base - s.pregrasp
                && x < base
                && y >= f_in
                && y <= f_out
                && z <= h.height / 2.0;
            palm || finger
        })
        .count()
}

#[test]
fn kept_hands_reach_their_grasp_without_meeting_the_cloud() {
    // Touching blocks: hands whose fingers are free at the grasp but whose palm (60 × 120 ×
    // 70 mm on the Robotiq) or fingers on the way in from the pre-grasp meet a neighbour.
    let with_body = GraspSearch {
        samples: 300,
        body_check: true,
        ..GraspSearch::default()
    };
    let without = GraspSearch {
        body_check: false,
        ..with_body.clone()
    };
    let (cfg, cloud, normals) = dense_clutter_cloud(&with_body);
    let kept = |s: &GraspSearch| {
        let (_, kept, rep) = search_fused(&cfg, &cloud, &normals, s);
        (kept, rep)
    };
    let (all, rep_all) = kept(&without);
    let (free, rep) = kept(&with_body);
    let meeting = |k: &[GraspCandidate]| {
        k.iter()
            .filter(|g| points_on_the_way_in(g, &cloud.points, &with_body) > 0)
            .count()
    };
    // Without the check some kept hands plough into a neighbour: the check has work to do.
    assert!(meeting(&all) > 10, "{rep_all:?}");
    assert_eq!(rep_all.removed_body, 0);
    // With it none does, exactly those are removed, and the rest are kept unchanged.
    assert_eq!(meeting(&free), 0, "{rep:?}");
    assert_eq!(rep.removed_body, meeting(&all));
    assert_eq!(free.len() + rep.removed_body, all.len());
    assert!(free.iter().all(|g| all.contains(g)));
}

#[test]
fn a_low_block_keeps_top_down_hands_that_stop_at_the_table() {
    // A 3 cm tall block: a top-down hand deepened to its fingers' full 6 cm would reach 2–3 cm
    // into the table, which is not in the cloud; the filters then remove it (its centre is
    // below the table top, its fingers in it).
    let cfg = Config::default();
    let world = lone(
        ObjectModel::cuboid("low", 0.05, 0.05, 0.03, 0.1),
        Isometry3::translation(-0.5, 0.0, 0.015),
    );
    let (vs, fused) = observe(&world, &cfg);
    let voxel = fused.voxel_filter(search().voxel as f32).unwrap();
    let top_down = |s: &GraspSearch| {
        let (_, kept, rep) =
            generate_views(&views(&vs), &cfg.workspace, None, s, &Seeds::new(1)).unwrap();
        let down: Vec<GraspCandidate> =
            kept.into_iter().filter(|g| g.approach().z < -0.9).collect();
        (down, rep)
    };
    let (before, rep_before) = top_down(&GraspSearch {
        stop_at_table: false,
        ..search()
    });
    let stopping = search();
    assert!(stopping.stop_at_table, "the default");
    let (after, rep_after) = top_down(&stopping);
    eprintln!(
        "top-down antipodal hands kept: {} deepened freely ({} kept in all), {} stopping at the table ({})",
        before.len(),
        rep_before.after_filters,
        after.len(),
        rep_after.after_filters
    );
    assert!(
        after.len() > before.len() && rep_after.after_filters > rep_before.after_filters,
        "{} top-down hands stopping at the table against {} without",
        after.len(),
        before.len()
    );
    for g in &after {
        // Collision-free, antipodal, fingers above the table's tolerance, and closing on the
        // block's sides below its top.
        check_candidate(g, &voxel.points, &stopping);
        let bottom = pushgrasp::grasp::sampler::finger_bottom(g, &stopping.hand);
        assert!(
            bottom >= -stopping.table_tolerance,
            "fingers at {bottom:.4} m"
        );
        assert!(g.pose.translation.z < 0.03 + stopping.hand.centre_from_tip);
    }
}

#[test]
fn the_approach_filter_removes_exactly_the_hands_tilted_past_its_bound() {
    // Dense clutter offers hands from pointing down to nearly horizontal; a 45° bound keeps
    // the steeper ones unchanged and removes the rest, and a bound past π/2 is refused.
    let all = GraspSearch {
        samples: 300,
        ..GraspSearch::default()
    };
    assert_eq!(all.max_tilt, std::f64::consts::FRAC_PI_2, "the default");
    let bound = 45f64.to_radians();
    let steep = GraspSearch {
        max_tilt: bound,
        ..all.clone()
    };
    let (cfg, cloud, normals) = dense_clutter_cloud(&all);
    let (_, kept_all, rep_all) = search_fused(&cfg, &cloud, &normals, &all);
    let (_, kept, rep) = search_fused(&cfg, &cloud, &normals, &steep);
    let tilt = |g: &GraspCandidate| (-g.approach().z).acos();
    let past = kept_all.iter().filter(|g| tilt(g) > bound).count();
    assert!(past > 10, "the bound has hands to remove: {rep_all:?}");
    assert!(kept.iter().all(|g| tilt(g) <= bound));
    assert_eq!(kept.len() + past, kept_all.len());
    // (A tilted hand the table filter removed before is now removed by the approach filter.)
    assert_eq!(
        rep.removed_approach + rep.removed_table,
        rep_all.removed_approach + rep_all.removed_table + past
    );
    assert!(rep.removed_approach >= rep_all.removed_approach + past);
    assert!(kept.iter().all(|g| kept_all.contains(g)));
    let err = GraspSearch {
        max_tilt: 2.0,
        ..all.clone()
    }
    .validate("cfg.toml")
    .unwrap_err()
    .to_string();
    assert!(err.contains("grasp.max_tilt"), "{err}");
}

/// VPG's top-down grasps get the executability check Ours's candidates get: of a ranked list
/// whose first grasp the arm cannot execute, the environment chooses the next one it can.
#[test]
fn an_unreachable_top_down_grasp_gives_way_to_the_next_ranked() {
    use pushgrasp::env::{executable_choice, topdown_pose};
    use pushgrasp::policy::{Action, Decision};
    let cfg = pushgrasp::config::Config::default();
    let FourObjects {
        mut obs,
        kin,
        search,
        natural,
    } = four_objects(&cfg);
    let h = &obs.heightmap;
    // Scan the workspace coarsely for one hand the arm cannot execute and one it can.
    let (mut bad, mut good) = (None, None);
    for row in (0..h.rows).step_by(8) {
        for col in (0..h.cols).step_by(8) {
            for rotation in [0, 4] {
                let pose = topdown_pose(&obs, (row, col), rotation, &natural);
                let ok = pushgrasp::grasp::sampler::pose_executable(&kin, &pose, &search);
                let slot = if ok { &mut good } else { &mut bad };
                slot.get_or_insert(((row, col), rotation));
            }
        }
    }
    let (bad, good) = (
        bad.expect("an unreachable hand"),
        good.expect("a reachable one"),
    );
    let grasp = |(pixel, rotation): ((usize, usize), usize), score| Decision {
        action: Action::GraspTopDown { pixel, rotation },
        score,
    };
    let push = |(pixel, rotation): ((usize, usize), usize), score| Decision {
        action: Action::Push { pixel, rotation },
        score,
    };
    let (bad_push, good_push) = push_pair(&cfg, &obs, &kin, &search, &natural);
    let chosen = executable_choice(
        &mut obs,
        vec![grasp(bad, 0.9), grasp(good, 0.5), push(good_push, 0.1)],
        &kin,
        &search,
        &cfg,
    );
    assert_eq!(chosen.action, grasp(good, 0.5).action);
    // With no executable grasp ranked above it, the push.
    let ranked = vec![grasp(bad, 0.9), push(good_push, 0.1)];
    let chosen = executable_choice(&mut obs, ranked, &kin, &search, &cfg);
    assert_eq!(chosen.action, push(good_push, 0.1).action);
    // A push the arm cannot make gives way to the next ranked, a grasp or a push.
    let ranked = vec![push(bad_push, 0.9), grasp(good, 0.5)];
    let chosen = executable_choice(&mut obs, ranked, &kin, &search, &cfg);
    assert_eq!(chosen.action, grasp(good, 0.5).action);
    let ranked = vec![push(bad_push, 0.9), push(good_push, 0.5)];
    let chosen = executable_choice(&mut obs, ranked, &kin, &search, &cfg);
    assert_eq!(chosen.action, push(good_push, 0.5).action);
}

/// A seeded scene of 4 test shapes as the environment observes it, with the arm's kinematics,
/// the grasp search and the arm's natural closing axis.
struct FourObjects {
    obs: pushgrasp::policy::Observation,
    kin: pushgrasp::robot::Kinematics,
    search: GraspSearch,
    natural: Vector3<f64>,
}

fn four_objects(cfg: &Config) -> FourObjects {
    use pushgrasp::env::{Env, SceneSpec};
    let mut env = Env::new(cfg, Seeds::new(cfg.seed)).unwrap();
    env.reset(&SceneSpec::Random {
        set: pushgrasp::sim::ShapeSet::Test,
        n: 4,
    })
    .unwrap();
    let (_, kin) = robot_setup(cfg).unwrap();
    FourObjects {
        obs: env.observe().unwrap(),
        kin,
        search: cfg.grasp_search(),
        natural: env.control().ctl.natural_closing(),
    }
}

/// A push's start pixel and rotation.
type PushAt = ((usize, usize), usize);

/// A push (pixel, rotation) of `obs` the arm cannot make and one it can, as the environment
/// would run them (`push_start`, the closing sign `push_closing` picks), found by a coarse scan.
fn push_pair(
    cfg: &pushgrasp::config::Config,
    obs: &pushgrasp::policy::Observation,
    kin: &pushgrasp::robot::Kinematics,
    search: &pushgrasp::grasp::GraspSearch,
    natural: &nalgebra::Vector3<f64>,
) -> (PushAt, PushAt) {
    use pushgrasp::control::primitives::{push_closing, push_executable};
    let h = &obs.heightmap;
    let (tip, c) = (search.hand.centre_from_tip, &cfg.control);
    let (mut bad, mut good) = (None, None);
    for row in (4..h.rows).step_by(24) {
        for col in (4..h.cols).step_by(24) {
            for rotation in [0, 4, 8, 12] {
                let theta = std::f64::consts::TAU * rotation as f64 / 16.0;
                let start =
                    pushgrasp::env::push_start(h, h.world_of(row, col), theta, &search.hand, cfg);
                if start.length < c.push_min_stroke_m {
                    continue;
                }
                let sign = push_closing(kin, &start, tip, natural, c);
                let slot = if push_executable(kin, &start, tip, &sign, c) {
                    &mut good
                } else {
                    &mut bad
                };
                slot.get_or_insert(((row, col), rotation));
            }
        }
    }
    (
        bad.expect("a push the arm cannot make"),
        good.expect("a push it can"),
    )
}

/// With `control.push_sweep_check`, a push whose joint move onto its approach would sweep the
/// arm through the clutter (here: a wall 40 cm high everywhere but 8 cm around the push's
/// start) gives way to the next ranked action; over the scene as observed it is taken.
#[test]
fn a_push_whose_approach_sweeps_through_the_clutter_gives_way_with_the_sweep_check() {
    use pushgrasp::control::PushClear;
    use pushgrasp::env::executable_choice;
    use pushgrasp::policy::{Action, Decision};
    let mut cfg = pushgrasp::config::Config::default();
    cfg.control.push_sweep_check = true;
    // The wall must not change the push itself: its stroke and surface look only near the start.
    cfg.control.push_keep_pushed_inside = false;
    cfg.control.push_clear = PushClear::Tip;
    let FourObjects {
        mut obs,
        kin,
        search,
        natural,
    } = four_objects(&cfg);
    let (_, (pixel, rotation)) = push_pair(&cfg, &obs, &kin, &search, &natural);
    let push = Decision {
        action: Action::Push { pixel, rotation },
        score: 0.9,
    };
    let other = Decision {
        action: Action::Push {
            pixel: (pixel.0, pixel.1),
            rotation: (rotation + 8) % 16,
        },
        score: 0.1,
    };
    let ranked = || vec![push.clone(), other.clone()];
    let chosen = executable_choice(&mut obs, ranked(), &kin, &search, &cfg);
    assert_eq!(
        chosen.action, push.action,
        "taken over the scene as observed"
    );
    let h = &mut obs.heightmap;
    let [sx, sy] = h.world_of(pixel.0, pixel.1);
    for r in 0..h.rows {
        for c in 0..h.cols {
            let [x, y] = h.world_of(r, c);
            if (x - sx).hypot(y - sy) > 0.08 {
                h.heights[r * h.cols + c] = 0.4;
            }
        }
    }
    let chosen = executable_choice(&mut obs, ranked(), &kin, &search, &cfg);
    assert_ne!(chosen.action, push.action, "refused behind the wall");
    cfg.control.push_sweep_check = false;
    let chosen = executable_choice(&mut obs, ranked(), &kin, &search, &cfg);
    assert_eq!(chosen.action, push.action, "taken without the check");
}
