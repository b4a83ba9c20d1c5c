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

    /// The highest value over the pixels whose centres lie in the world box `lo`..`hi`
    /// ((x, y), m), `None` when the box holds no pixel with a value.
    pub fn max_in_box(&self, lo: [f64; 2], hi: [f64; 2]) -> Option<f64> {
        let r = self.resolution;
        let ws = &self.workspace;
        let first = |v: f64, o: f64| ((v - o) / r - 0.5).ceil().max(0.0) as usize;
        let last = |v: f64, o: f64| ((v - o) / r - 0.5).floor();
        let (c0, r0) = (first(lo[0], ws.x[0]), first(lo[1], ws.y[0]));
        let (c1, r1) = (last(hi[0], ws.x[0]), last(hi[1], ws.y[0]));
        if c1 < 0.0 || r1 < 0.0 {
            return None;
        }
        let (c1, r1) = (
            (c1 as usize).min(self.cols - 1),
            (r1 as usize).min(self.rows - 1),
        );
        if c0 > c1 || r0 > r1 {
            return None;
        }
        (r0..=r1)
            .flat_map(|row| &self.heights[row * self.cols + c0..=row * self.cols + c1])
            .filter(|v| !v.is_nan())
            .fold(None, |best: Option<f32>, &v| {
                Some(best.map_or(v, |b| b.max(v)))
            })
            .map(f64::from)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_highest_value_in_a_box_counts_only_the_pixels_inside_it() {
        let ws = Workspace::default();
        let mut h = Heightmap::bare(&ws, 0.01).unwrap();
        h.heights.iter_mut().for_each(|v| *v = f32::NAN);
        let [x, y] = h.world_of(5, 7);
        h.heights[5 * h.cols + 7] = 0.2;
        h.heights[5 * h.cols + 8] = 0.05;
        // Around pixel (5, 7): its value; beside it (only (5, 8) inside): that one's.
        assert_eq!(
            h.max_in_box([x - 0.004, y - 0.004], [x + 0.004, y + 0.004]),
            Some(0.2_f32 as f64)
        );
        assert_eq!(
            h.max_in_box([x + 0.006, y - 0.004], [x + 0.014, y + 0.004]),
            Some(0.05_f32 as f64)
        );
        // Pixels without a value, a box off the map or between pixel centres: none.
        assert_eq!(
            h.max_in_box([x + 0.016, y - 0.004], [x + 0.05, y + 0.004]),
            None
        );
        assert_eq!(
            h.max_in_box([ws.x[1] + 0.01, y], [ws.x[1] + 0.2, y + 0.1]),
            None
        );
        assert_eq!(
            h.max_in_box([x + 0.001, y - 0.004], [x + 0.004, y + 0.004]),
            None
        );
        // A box over the whole map and beyond: the highest of all.
        assert_eq!(
            h.max_in_box([-10.0, -10.0], [10.0, 10.0]),
            Some(0.2_f32 as f64)
        );
    }
}
