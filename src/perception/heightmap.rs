//! VPG-style orthographic heightmaps over the workspace: each pixel keeps the highest point
//! above it; height is z − z_min of the workspace; empty pixels are NaN.
//! Pixel (row, col) covers x = x_min + (col + 0.5)·res, y = y_min + (row + 0.5)·res.

use super::cloud::Cloud;
use crate::config::Workspace;
use crate::error::{Error, Result};

/// Colour and depth heightmaps of the workspace.
#[derive(Clone, Debug, PartialEq)]
pub struct Heightmap {
    /// Pixels along y.
    pub rows: usize,
    /// Pixels along x.
    pub cols: usize,
    /// Pixel size, m.
    pub resolution: f64,
    /// The workspace it covers.
    pub workspace: Workspace,
    /// Height above the workspace floor, m, row-major; NaN where no point fell.
    pub heights: Vec<f32>,
    /// Colour of the highest point, row-major; black where empty.
    pub colors: Vec<[u8; 3]>,
}

impl Heightmap {
    /// Grid size of a workspace at `resolution`.
    pub fn shape(ws: &Workspace, resolution: f64) -> Result<(usize, usize)> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(Error::invalid(
                "heightmap resolution",
                format!("must be > 0, got {resolution}"),
            ));
        }
        let cols = ((ws.x[1] - ws.x[0]) / resolution).round() as usize;
        let rows = ((ws.y[1] - ws.y[0]) / resolution).round() as usize;
        if rows == 0 || cols == 0 || rows * cols > 16_000_000 {
            return Err(Error::invalid(
                "heightmap resolution",
                format!("gives a {rows} × {cols} grid"),
            ));
        }
        Ok((rows, cols))
    }

    /// The bare table: every pixel of the workspace at height 0, black.
    pub fn bare(ws: &Workspace, resolution: f64) -> Result<Heightmap> {
        let (rows, cols) = Self::shape(ws, resolution)?;
        Ok(Heightmap {
            rows,
            cols,
            resolution,
            workspace: *ws,
            heights: vec![0.0; rows * cols],
            colors: vec![[0; 3]; rows * cols],
        })
    }

    /// The highest value within `radius` (m) of (x, y), 0 when empty or outside the map.
    pub fn max_within(&self, x: f64, y: f64, radius: f64) -> f64 {
        let Some((row, col)) = self.pixel_of(x, y) else {
            return 0.0;
        };
        if radius < 0.0 {
            return 0.0;
        }
        let r = (radius / self.resolution).ceil() as usize;
        let (c0, c1) = (col.saturating_sub(r), (col + r).min(self.cols - 1));
        (row.saturating_sub(r)..=(row + r).min(self.rows - 1))
            .flat_map(|rr| &self.heights[rr * self.cols + c0..=rr * self.cols + c1])
            .fold(0.0f32, |best, &v| if v > best { v } else { best }) as f64
    }

    /// Projects one or several world-frame clouds (several cameras) onto the workspace grid.
    pub fn from_clouds(clouds: &[&Cloud], ws: &Workspace, resolution: f64) -> Result<Heightmap> {
        let (rows, cols) = Self::shape(ws, resolution)?;
        let mut heights = vec![f32::NAN; rows * cols];
        let mut colors = vec![[0u8; 3]; rows * cols];
        for cloud in clouds {
            for (i, p) in cloud.points.iter().enumerate() {
                let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
                if !(x.is_finite() && y.is_finite() && z.is_finite()) || z > ws.z[1] || z < ws.z[0]
                {
                    continue;
                }
                let col = ((x - ws.x[0]) / resolution).floor();
                let row = ((y - ws.y[0]) / resolution).floor();
                if col < 0.0 || row < 0.0 || col >= cols as f64 || row >= rows as f64 {
                    continue;
                }
                let k = row as usize * cols + col as usize;
                let h = (z - ws.z[0]) as f32;
                if heights[k].is_nan() || h > heights[k] {
                    heights[k] = h;
                    if let Some(c) = cloud.colors.get(i) {
                        colors[k] = *c;
                    }
                }
            }
        }
        Ok(Heightmap {
            rows,
            cols,
            resolution,
            workspace: *ws,
            heights,
            colors,
        })
    }

    /// World (x, y) of a pixel centre, m.
    pub fn world_of(&self, row: usize, col: usize) -> [f64; 2] {
        [
            self.workspace.x[0] + (col as f64 + 0.5) * self.resolution,
            self.workspace.y[0] + (row as f64 + 0.5) * self.resolution,
        ]
    }

    /// The pixel (row, col) over world (x, y), if inside.
    pub fn pixel_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let col = ((x - self.workspace.x[0]) / self.resolution).floor();
        let row = ((y - self.workspace.y[0]) / self.resolution).floor();
        (col >= 0.0 && row >= 0.0 && (col as usize) < self.cols && (row as usize) < self.rows)
            .then_some((row as usize, col as usize))
    }

    /// Heights with empty pixels set to `fill` (e.g. 0 for a net's input).
    pub fn filled(&self, fill: f32) -> Vec<f32> {
        self.heights
            .iter()
            .map(|h| if h.is_nan() { fill } else { *h })
            .collect()
    }

    /// Number of empty pixels.
    pub fn empty_pixels(&self) -> usize {
        self.heights.iter().filter(|h| h.is_nan()).count()
    }
}
