//! A PNG of per-trial metrics (plotters, no text so it needs no fonts): for each trial a bar of
//! its actions (grey), of its successful grasps (green) and of its lost objects (red), with a
//! green or red strip under it for completed or incomplete trials.

use plotters::prelude::*;
use std::path::Path;

use super::metrics::TrialResult;
use crate::error::{Error, Result};

/// Writes the per-trial chart.
pub fn per_trial(trials: &[TrialResult], path: &Path) -> Result<()> {
    let err = |e: String| Error::Io {
        path: path.into(),
        error: std::io::Error::other(e),
    };
    let n = trials.len().max(1);
    let width = (40 * n as u32 + 40).clamp(320, 2400);
    let root = BitMapBackend::new(path, (width, 300)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let top = trials.iter().map(|t| t.actions).max().unwrap_or(1).max(1) as i32;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_2d(0..(3 * n as i32), -1..top)
        .map_err(|e| err(e.to_string()))?;
    for (k, t) in trials.iter().enumerate() {
        let x = 3 * k as i32;
        let bars = [
            (x, t.actions as i32, RGBColor(150, 150, 150)),
            (x + 1, t.grasp_successes as i32, RGBColor(60, 160, 60)),
            (x + 2, t.lost as i32, RGBColor(200, 60, 60)),
        ];
        for (bx, h, colour) in bars {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(bx, 0), (bx + 1, h)],
                    colour.filled(),
                )))
                .map_err(|e| err(e.to_string()))?;
        }
        let strip = if t.completed {
            RGBColor(60, 160, 60)
        } else {
            RGBColor(200, 60, 60)
        };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x, -1), (x + 3, 0)],
                strip.filled(),
            )))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))
}
