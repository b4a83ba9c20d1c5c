//! Perception: simulated RGB-D cameras (a software rasteriser), world-frame point clouds
//! (PCL filters and normals), VPG-style heightmaps, and scene change through OpenCV.

pub mod camera;
pub mod change;
pub mod cloud;
pub mod frames;
pub mod heightmap;
pub mod images;
pub mod params;
pub mod raster;

use std::time::Instant;

use crate::config::{Config, PerceptionConfig};
use crate::error::{Error, Result};
use crate::rng::Seeds;
use crate::sim::World;
use camera::{Camera, DepthNoise, Intrinsics};
use cloud::Cloud;
use heightmap::Heightmap;
use raster::RgbdImage;

/// The cameras of a configuration.
pub fn cameras(cfg: &PerceptionConfig) -> Result<Vec<Camera>> {
    cfg.cameras
        .iter()
        .map(|c| {
            let k =
                Intrinsics::from_fov(c.width, c.height, c.fov_deg.to_radians(), c.near_m, c.far_m);
            let mut cam = Camera::look_at(k, c.eye, c.target, c.up)?;
            if c.noise_sigma0_m > 0.0 || c.noise_sigma2_per_m > 0.0 {
                cam.noise = Some(DepthNoise {
                    sigma0: c.noise_sigma0_m,
                    sigma2: c.noise_sigma2_per_m,
                });
            }
            Ok(cam)
        })
        .collect()
}

/// Wall time of each stage of one observation, ms (for reports and benches only).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Timings {
    pub render_ms: f64,
    pub cloud_ms: f64,
    pub heightmap_ms: f64,
}

/// What the robot sees at one decision: per-camera images and clouds, the fused cloud of the
/// workspace without the table, and the heightmap.
#[derive(Clone, Debug)]
pub struct Observation {
    pub cameras: Vec<Camera>,
    pub images: Vec<RgbdImage>,
    /// Organised world-frame clouds, one per camera.
    pub camera_clouds: Vec<Cloud>,
    /// Each camera's cloud cropped to the workspace, table removed (what the grasp search
    /// reads), unorganised.
    pub views: Vec<Cloud>,
    /// All cameras' `views` fused.
    pub cloud: Cloud,
    pub heightmap: Heightmap,
    pub timings: Timings,
}

/// `f` of every input, in order, on up to `threads` threads at once (for the cameras' images
/// and clouds, each a pure function of its inputs: the result does not depend on `threads`).
pub(crate) fn on_threads<I: Sync, T: Send>(
    threads: usize,
    inputs: &[I],
    f: impl Fn(&I) -> T + Sync,
) -> Vec<T> {
    let mut out = Vec::with_capacity(inputs.len());
    for group in inputs.chunks(threads.max(1)) {
        std::thread::scope(|s| {
            let f = &f;
            let rest: Vec<_> = group[1..].iter().map(|x| s.spawn(move || f(x))).collect();
            out.push(f(&group[0]));
            out.extend(
                rest.into_iter()
                    .map(|h| h.join().expect("a perception thread panicked")),
            );
        });
    }
    out
}

/// Renders every camera, back-projects, fuses and builds the heightmap. Depth noise (when
/// configured) draws from the "depth_noise" stream of `seeds` — pass a per-observation child.
pub fn observe(
    world: &World,
    cameras: &[Camera],
    cfg: &Config,
    seeds: &Seeds,
) -> Result<Observation> {
    observe_items(&raster::world_items(world)?, cameras, cfg, seeds)
}

/// As [`observe`], from the world's geometry captured earlier by [`raster::world_items`] (the
/// control loop captures it at the decision's request tick and renders on its worker thread).
pub fn observe_items(
    items: &[raster::Item],
    cameras: &[Camera],
    cfg: &Config,
    seeds: &Seeds,
) -> Result<Observation> {
    let t0 = Instant::now();
    let mut images = on_threads(cfg.threads, cameras, |cam| raster::render(cam, items));
    // The noise in camera order from one stream, so the images do not depend on the threads.
    let mut noise_rng = seeds.stream("depth_noise");
    for (cam, img) in cameras.iter().zip(&mut images) {
        if let Some(n) = cam.noise {
            n.apply(&mut img.depth, &mut noise_rng);
        }
        images::quantize_depth(&mut img.depth, cfg.perception.depth_unit_m);
    }
    let render_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut obs = observe_images(cameras, images, cfg)?;
    obs.timings.render_ms = render_ms;
    Ok(obs)
}

/// The clouds, the fused grasp cloud and the heightmap from camera frames (rendered, or read
/// from files with their calibration: [`frames`]).
pub fn observe_images(
    cameras: &[Camera],
    images: Vec<RgbdImage>,
    cfg: &Config,
) -> Result<Observation> {
    if cameras.len() != images.len() {
        return Err(Error::invalid(
            "camera frames",
            format!("{} cameras but {} images", cameras.len(), images.len()),
        ));
    }
    for (i, (c, img)) in cameras.iter().zip(&images).enumerate() {
        let k = &c.intrinsics;
        if (img.width, img.height) != (k.width, k.height)
            || img.rgb.len() != k.width * k.height
            || img.depth.len() != k.width * k.height
        {
            return Err(Error::invalid(
                format!("camera {i} frame"),
                format!(
                    "{} × {} image for a {} × {} camera",
                    img.width, img.height, k.width, k.height
                ),
            ));
        }
    }
    let t1 = Instant::now();
    let (ws, clearance) = (&cfg.workspace, cfg.perception.table_clearance_m as f32);
    let pairs: Vec<(&Camera, &RgbdImage)> = cameras.iter().zip(&images).collect();
    let clouds = on_threads(cfg.threads, &pairs, |&(c, i)| {
        let cloud = Cloud::from_rgbd(c, i);
        let view = cloud.workspace_part(ws, clearance);
        (cloud, view)
    });
    let (camera_clouds, views): (Vec<Cloud>, Vec<Cloud>) = clouds.into_iter().unzip();
    let mut cloud = Cloud::fuse(&views.iter().collect::<Vec<_>>());
    if cfg.perception.outlier_k > 0 {
        cloud =
            cloud.remove_outliers(cfg.perception.outlier_k, cfg.perception.outlier_std as f32)?;
    }
    let refs: Vec<&Cloud> = camera_clouds.iter().collect();
    let t2 = Instant::now();
    let heightmap =
        Heightmap::from_clouds(&refs, &cfg.workspace, cfg.perception.heightmap_resolution_m)?;
    let t3 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    let timings = Timings {
        render_ms: 0.0,
        cloud_ms: ms(t1, t2),
        heightmap_ms: ms(t2, t3),
    };
    Ok(Observation {
        cameras: cameras.to_vec(),
        images,
        camera_clouds,
        views,
        cloud,
        heightmap,
        timings,
    })
}
