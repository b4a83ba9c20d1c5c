//! `decide` on frames from files: the frames and calibration `render` writes give the same
//! action as the environment's own observation of that scene; bad files are named.

use pushgrasp::config::Config;
use pushgrasp::env::{decide_on_frames, executable_choice, Env, SceneSpec};
use pushgrasp::perception::{self, frames, images};
use pushgrasp::rng::Seeds;
use pushgrasp::sim::ShapeSet;
use std::path::Path;

#[test]
fn frames_from_render_give_the_environments_decision() {
    let cfg = Config::default();
    let seeds = Seeds::new(cfg.seed);
    let mut env = Env::new(&cfg, seeds).unwrap();
    env.reset(&SceneSpec::Random {
        set: ShapeSet::Test,
        n: 8,
    })
    .unwrap();
    let (_, kin) = pushgrasp::plant::robot_setup(&cfg).unwrap();
    let search = cfg.grasp_search();
    // The environment's own observation (its first: index 1) and the frames of that moment.
    let own = env.observe().unwrap();
    let world = &env.control().ctl.robot.world;
    let cams = perception::cameras(&cfg.perception).unwrap();
    let seen = perception::observe(world, &cams, &cfg, &seeds.child("observation", 1)).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for (i, img) in seen.images.iter().enumerate() {
        let f = frames::frame_files(i);
        images::write_rgb(img, &tmp.path().join(f.rgb)).unwrap();
        images::write_depth(img, &tmp.path().join(f.depth)).unwrap();
    }
    frames::write_cameras(&tmp.path().join("cameras.json"), &cams).unwrap();
    let read = frames::read_cameras(&tmp.path().join("cameras.json")).unwrap();
    assert_eq!(read.len(), cams.len());
    let (cams2, imgs): (Vec<_>, Vec<_>) = read
        .into_iter()
        .map(|(c, rgb, depth)| {
            let img = frames::read_frame(&c, &rgb, &depth).unwrap();
            (c, img)
        })
        .unzip();
    for (a, b) in cams.iter().zip(&cams2) {
        assert!((a.pose.translation.vector - b.pose.translation.vector).norm() < 1e-9);
    }
    for policy in [
        "geometric",
        "model:assets/models/ours.ot",
        "model:assets/models/vpg.ot",
    ] {
        let model = policy.replace(
            "assets/",
            &format!("{}/../../assets/", env!("CARGO_MANIFEST_DIR")),
        );
        pushgrasp_nets::register();
        let mut p = pushgrasp::eval::run::make_policy(&model, &seeds, &cfg).unwrap();
        let mut own = own.clone();
        let ranked = p.ranked(&own);
        let mine = executable_choice(&mut own, ranked, &kin, &search, &cfg);
        let mut p2 = pushgrasp::eval::run::make_policy(&model, &seeds, &cfg).unwrap();
        let (obs, theirs) = decide_on_frames(
            &cfg,
            p2.as_mut(),
            &cams2,
            imgs.clone(),
            &seeds.child("grasp_sampling", 1),
        )
        .unwrap();
        // The simulated cameras deliver 16-bit millimetres as the files do: the same
        // perception, candidates and choice, exactly. VPG ranks no candidates: its decision
        // skips the search and chooses what it chooses on an observation with them.
        let vpg = policy.ends_with("vpg.ot");
        assert_eq!(p2.ranks_candidates(), !vpg, "{policy}");
        let offered = if vpg { 0 } else { own.candidates.len() };
        assert_eq!(obs.candidates.len(), offered, "{policy}");
        let bits = |h: &[f32]| h.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert!(
            bits(&own.heightmap.heights) == bits(&obs.heightmap.heights),
            "{policy}: the heightmaps differ"
        );
        assert_eq!(mine.action, theirs.action, "{policy}");
    }
}

#[test]
fn bad_camera_files_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("cameras.json");
    std::fs::write(&p, "[\n  {\"width\": 640,\n   \"oops\"\n").unwrap();
    let e = frames::read_cameras(&p).unwrap_err().to_string();
    assert!(e.contains("cameras.json") && e.contains("line"), "{e}");
    // A valid calibration with a wrong-sized and an 8-bit depth image.
    let cfg = Config::default();
    let cams = perception::cameras(&cfg.perception).unwrap();
    frames::write_cameras(&p, &cams[..1]).unwrap();
    let (cam, rgb, depth) = frames::read_cameras(&p).unwrap().remove(0);
    image::RgbImage::new(8, 8).save(&rgb).unwrap();
    let e = frames::read_frame(&cam, &rgb, &depth)
        .unwrap_err()
        .to_string();
    assert!(e.contains("rgb.png") && e.contains("8 × 8"), "{e}");
    let (w, h) = (cam.intrinsics.width as u32, cam.intrinsics.height as u32);
    image::RgbImage::new(w, h).save(&rgb).unwrap();
    image::GrayImage::new(w, h).save(&depth).unwrap();
    let e = frames::read_frame(&cam, &rgb, &depth)
        .unwrap_err()
        .to_string();
    assert!(e.contains("depth.png") && e.contains("16-bit"), "{e}");
    let missing = frames::read_frame(&cam, &rgb, Path::new("/nonexistent/depth.png"));
    assert!(missing
        .unwrap_err()
        .to_string()
        .contains("/nonexistent/depth.png"));
}
