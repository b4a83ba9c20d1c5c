//! An overlay PNG of grasp candidates on the colour heightmap: each candidate's closing axis as
//! a segment through its centre, as wide as the grasp, red (low quality) to green (high).

use image::{Rgb, RgbImage};
use std::path::Path;

use super::GraspCandidate;
use crate::error::{Error, Result};
use crate::perception::heightmap::Heightmap;

/// Draws the 100 best candidates (by quality) on the heightmap, scaled 3× for legibility.
pub fn write(h: &Heightmap, candidates: &[GraspCandidate], path: &Path) -> Result<()> {
    let scale = 3u32;
    let (w, ht) = (h.cols as u32 * scale, h.rows as u32 * scale);
    let mut img = RgbImage::new(w, ht);
    let has_colour = h.colors.iter().any(|c| *c != [0, 0, 0]);
    for r in 0..h.rows {
        for c in 0..h.cols {
            let i = r * h.cols + c;
            let px = if has_colour {
                h.colors[i]
            } else {
                let v = (h.heights[i].max(0.0) * 2000.0).min(255.0) as u8;
                [v, v, v]
            };
            for dy in 0..scale {
                for dx in 0..scale {
                    img.put_pixel(c as u32 * scale + dx, r as u32 * scale + dy, Rgb(px));
                }
            }
        }
    }
    let mut best: Vec<&GraspCandidate> = candidates.iter().collect();
    best.sort_by(|a, b| b.quality.total_cmp(&a.quality));
    for g in best.iter().take(100).rev() {
        let t = g.pose.translation.vector;
        let cl = g.closing();
        let q = g.quality.clamp(0.0, 1.0);
        let colour = Rgb([(255.0 * (1.0 - q)) as u8, (255.0 * q) as u8, 40]);
        let half = (g.width / 2.0 + 0.01).max(0.01);
        let steps = 60;
        for s in 0..=steps {
            let f = -1.0 + 2.0 * s as f64 / steps as f64;
            let (x, y) = (t.x + cl.x * half * f, t.y + cl.y * half * f);
            let col = (x - h.workspace.x[0]) / h.resolution * scale as f64;
            let row = (y - h.workspace.y[0]) / h.resolution * scale as f64;
            if col >= 0.0 && row >= 0.0 && (col as u32) < w && (row as u32) < ht {
                img.put_pixel(col as u32, row as u32, colour);
            }
        }
    }
    img.save(path).map_err(|e| Error::Io {
        path: path.into(),
        error: std::io::Error::other(e.to_string()),
    })
}
