//! Perception stages on a settled random scene: the median wall time of each.

use serde::Serialize;

use super::median_ms;
use crate::config::Config;
use crate::error::Result;
use crate::perception::{self, cloud::Cloud, heightmap::Heightmap, raster};

/// What `bench perception` measured (medians, ms).
#[derive(Clone, Debug, Serialize)]
pub struct PerceptionReport {
    pub objects: usize,
    pub repeat: usize,
    pub threads: usize,
    pub width: usize,
    pub height: usize,
    pub triangles: usize,
    pub points: usize,
    pub voxel_points: usize,
    pub render_ms: f64,
    pub render_raycast_ms: f64,
    pub cloud_ms: f64,
    pub voxel_ms: f64,
    pub outliers_ms: f64,
    pub normals_radius_ms: f64,
    pub normals_integral_ms: f64,
    pub heightmap_ms: f64,
    pub difference_ms: f64,
}

impl PerceptionReport {
    /// (stage, median ms) in pipeline order, for tables.
    pub fn stages(&self) -> [(&'static str, f64); 9] {
        [
            ("render (rasteriser)", self.render_ms),
            ("render (Bullet rays)", self.render_raycast_ms),
            ("cloud + crop + table", self.cloud_ms),
            ("voxel grid (PCL)", self.voxel_ms),
            ("outliers (PCL, k=20)", self.outliers_ms),
            ("normals radius (PCL)", self.normals_radius_ms),
            ("normals integral (PCL)", self.normals_integral_ms),
            ("heightmap", self.heightmap_ms),
            ("difference (OpenCV)", self.difference_ms),
        ]
    }
}

/// Times every perception stage on a settled `objects`-object test-set scene.
pub fn stages(
    cfg: &Config,
    objects: usize,
    repeat: usize,
    threads: usize,
) -> Result<PerceptionReport> {
    let world = super::settled_scene(cfg, objects)?;
    let cams = perception::cameras(&cfg.perception)?;
    let cam = cams[0];
    let items = raster::world_items(&world)?;
    let triangles = items.iter().map(|i| i.mesh.triangles.len()).sum();
    let mut img = raster::render(&cam, &items);
    let render_ms = median_ms(repeat, || {
        img = raster::render(&cam, &raster::world_items(&world)?);
        Ok(())
    })?;
    let render_raycast_ms = median_ms(repeat.min(3), || {
        raster::raycast_depth(&world, &cam)?;
        Ok(())
    })?;
    let mut organised = Cloud::default();
    let mut cloud = Cloud::default();
    let cloud_ms = median_ms(repeat, || {
        organised = Cloud::from_rgbd(&cam, &img);
        cloud = organised
            .crop(&cfg.workspace)
            .remove_table(cfg.perception.table_clearance_m as f32);
        Ok(())
    })?;
    let mut voxel = Cloud::default();
    let voxel_ms = median_ms(repeat, || {
        voxel = cloud.voxel_filter(cfg.grasp.voxel as f32)?;
        Ok(())
    })?;
    let outliers_ms = median_ms(repeat, || cloud.remove_outliers(20, 1.0).map(|_| ()))?;
    let view = cam.eye().map(|v| v as f32);
    let normals_radius_ms = median_ms(repeat, || {
        voxel
            .normals(cfg.grasp.normal_radius as f32, view, threads)
            .map(|_| ())
    })?;
    let normals_integral_ms = median_ms(repeat, || {
        organised.integral_normals(view, 0.02, 10.0).map(|_| ())
    })?;
    let res = cfg.perception.heightmap_resolution_m;
    let mut hm = Heightmap::from_clouds(&[&organised], &cfg.workspace, res)?;
    let heightmap_ms = median_ms(repeat, || {
        hm = Heightmap::from_clouds(&[&organised], &cfg.workspace, res)?;
        Ok(())
    })?;
    let before = hm.filled(0.0);
    let after: Vec<f32> = before.iter().map(|h| h + 0.02).collect();
    let difference_ms = median_ms(repeat, || {
        cfg.change
            .compare(&before, &after, hm.rows, hm.cols)
            .map(|_| ())
    })?;
    Ok(PerceptionReport {
        objects,
        repeat,
        threads,
        width: cam.intrinsics.width,
        height: cam.intrinsics.height,
        triangles,
        points: cloud.len(),
        voxel_points: voxel.len(),
        render_ms,
        render_raycast_ms,
        cloud_ms,
        voxel_ms,
        outliers_ms,
        normals_radius_ms,
        normals_integral_ms,
        heightmap_ms,
        difference_ms,
    })
}
