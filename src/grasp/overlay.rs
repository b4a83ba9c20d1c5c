//! An overlay PNG of grasp candidates on the colour heightmap (scaled 3×): the top K by score as
//! segments along their closing axis, as wide as the grasp, coloured by score on a viridis
//! scale with a legend (each outlined in black so it stays visible on any object's colour); the
//! chosen candidate drawn in magenta with its two fingers and its approach direction (an arrow
//! from the centre, the approach's projection on the table; a dot when it comes straight down).

use plotters::prelude::*;
use std::path::Path;

use super::GraspCandidate;
use crate::error::{Error, Result};
use crate::perception::heightmap::Heightmap;
use crate::plot::{init_font, FAMILY};

const SCALE: f64 = 3.0;
const TOP: u32 = 34;
const LEGEND: u32 = 120;

/// Viridis at t ∈ [0, 1] (five stops, linear between).
pub fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    } * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// What to draw.
pub struct Overlay<'a> {
    pub heightmap: &'a Heightmap,
    pub candidates: &'a [GraspCandidate],
    /// One score per candidate (quality, or the policy's Q).
    pub scores: &'a [f64],
    /// What the scores are, for the legend (e.g. "antipodal quality", "grasp Q").
    pub score_name: &'a str,
    /// The chosen candidate, if any.
    pub chosen: Option<usize>,
    /// How many of the best to draw.
    pub top: usize,
    pub title: &'a str,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.into(),
        error: std::io::Error::other(e.to_string()),
    }
}

/// The best candidates by quality, as `grasps --out` draws them.
pub fn write(h: &Heightmap, candidates: &[GraspCandidate], path: &Path) -> Result<()> {
    let scores: Vec<f64> = candidates.iter().map(|g| g.quality).collect();
    let title = format!("{} grasp candidates, best 100 by quality", candidates.len());
    draw(
        &Overlay {
            heightmap: h,
            candidates,
            scores: &scores,
            score_name: "antipodal quality",
            chosen: None,
            top: 100,
            title: &title,
        },
        path,
    )
}

/// Draws an overlay into `path`.
pub fn draw(o: &Overlay, path: &Path) -> Result<()> {
    init_font()?;
    let h = o.heightmap;
    if o.scores.len() != o.candidates.len() {
        return Err(Error::invalid(
            "grasp overlay",
            format!(
                "{} scores for {} candidates",
                o.scores.len(),
                o.candidates.len()
            ),
        ));
    }
    let (mw, mh) = (
        (h.cols as f64 * SCALE) as u32,
        (h.rows as f64 * SCALE) as u32,
    );
    let (w, ht) = (mw + LEGEND, mh + TOP);
    let mut buf = vec![255u8; (w * ht * 3) as usize];
    let has_colour = h.colors.iter().any(|c| *c != [0, 0, 0]);
    for y in 0..mh {
        for x in 0..mw {
            let (r, c) = ((y as f64 / SCALE) as usize, (x as f64 / SCALE) as usize);
            let i = r * h.cols + c;
            let px = if has_colour {
                h.colors[i]
            } else {
                let v = (h.heights[i].max(0.0) * 2000.0).min(255.0) as u8;
                [v, v, v]
            };
            let k = (((y + TOP) * w + x) * 3) as usize;
            buf[k..k + 3].copy_from_slice(&px);
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, ht)).into_drawing_area();
        let to_px = |x: f64, y: f64| -> (i32, i32) {
            (
                ((x - h.workspace.x[0]) / h.resolution * SCALE) as i32,
                ((y - h.workspace.y[0]) / h.resolution * SCALE) as i32 + TOP as i32,
            )
        };
        let mut order: Vec<usize> = (0..o.candidates.len()).collect();
        order.sort_by(|a, b| o.scores[*b].total_cmp(&o.scores[*a]).then(a.cmp(b)));
        order.truncate(o.top);
        let (lo, hi) = order
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), i| {
                (a.min(o.scores[*i]), b.max(o.scores[*i]))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        };
        let segment = |g: &GraspCandidate, extra: f64| {
            let t = g.pose.translation.vector;
            let cl = g.closing();
            let half = g.width / 2.0 + extra;
            (
                to_px(t.x - cl.x * half, t.y - cl.y * half),
                to_px(t.x + cl.x * half, t.y + cl.y * half),
            )
        };
        // Worst first, so the best are on top.
        for &i in order.iter().rev() {
            let g = &o.candidates[i];
            let (a, b) = segment(g, 0.005);
            let c = viridis((o.scores[i] - lo) / (hi - lo));
            root.draw(&PathElement::new(vec![a, b], BLACK.stroke_width(4)))
                .map_err(|e| io_err(path, e))?;
            root.draw(&PathElement::new(vec![a, b], c.stroke_width(2)))
                .map_err(|e| io_err(path, e))?;
        }
        if let Some(g) = o.chosen.and_then(|i| o.candidates.get(i)) {
            let magenta = RGBColor(255, 0, 200);
            let (a, b) = segment(g, 0.005);
            root.draw(&PathElement::new(vec![a, b], BLACK.stroke_width(6)))
                .map_err(|e| io_err(path, e))?;
            root.draw(&PathElement::new(vec![a, b], magenta.stroke_width(3)))
                .map_err(|e| io_err(path, e))?;
            // Fingers: short bars across the closing axis at each end.
            let t = g.pose.translation.vector;
            let cl = g.closing();
            let across = nalgebra::Vector2::new(-cl.y, cl.x);
            let across = if across.norm() > 1e-6 {
                across.normalize()
            } else {
                nalgebra::Vector2::x()
            };
            for s in [-1.0, 1.0] {
                let (fx, fy) = (
                    t.x + cl.x * s * (g.width / 2.0 + 0.005),
                    t.y + cl.y * s * (g.width / 2.0 + 0.005),
                );
                let f0 = to_px(fx - across.x * 0.008, fy - across.y * 0.008);
                let f1 = to_px(fx + across.x * 0.008, fy + across.y * 0.008);
                root.draw(&PathElement::new(vec![f0, f1], BLACK.stroke_width(7)))
                    .map_err(|e| io_err(path, e))?;
                root.draw(&PathElement::new(vec![f0, f1], magenta.stroke_width(4)))
                    .map_err(|e| io_err(path, e))?;
            }
            // Approach: an arrow from the centre along its projection on the table.
            let ap = g.approach();
            let centre = to_px(t.x, t.y);
            let flat = (ap.x * ap.x + ap.y * ap.y).sqrt();
            if flat > 0.15 {
                let len = 0.04 * flat;
                let tip = to_px(t.x + ap.x / flat * len, t.y + ap.y / flat * len);
                root.draw(&PathElement::new(vec![centre, tip], WHITE.stroke_width(5)))
                    .map_err(|e| io_err(path, e))?;
                root.draw(&PathElement::new(
                    vec![centre, tip],
                    magenta.stroke_width(2),
                ))
                .map_err(|e| io_err(path, e))?;
                root.draw(&Circle::new(tip, 4, magenta.filled()))
                    .map_err(|e| io_err(path, e))?;
            } else {
                root.draw(&Circle::new(centre, 5, magenta.filled()))
                    .map_err(|e| io_err(path, e))?;
            }
        }
        root.draw(&Text::new(
            o.title.to_string(),
            (6, 8),
            (FAMILY, 18).into_font().color(&BLACK),
        ))
        .map_err(|e| io_err(path, e))?;
        // Legend: a vertical colour bar with the score range, and the chosen mark.
        let (x0, y0, bar_h) = (mw as i32 + 14, TOP as i32 + 30, (mh as i32 - 120).max(60));
        root.draw(&Text::new(
            o.score_name.to_string(),
            (mw as i32 + 6, TOP as i32 + 6),
            (FAMILY, 13).into_font().color(&BLACK),
        ))
        .map_err(|e| io_err(path, e))?;
        for k in 0..bar_h {
            let c = viridis(1.0 - k as f64 / bar_h as f64);
            root.draw(&Rectangle::new(
                [(x0, y0 + k), (x0 + 18, y0 + k + 1)],
                c.filled(),
            ))
            .map_err(|e| io_err(path, e))?;
        }
        for (f, v) in [(0.0, hi), (0.5, (lo + hi) / 2.0), (1.0, lo)] {
            let y = y0 + (f * bar_h as f64) as i32;
            root.draw(&Text::new(
                format!("{v:.2}"),
                (x0 + 24, y - 6),
                (FAMILY, 13).into_font().color(&BLACK),
            ))
            .map_err(|e| io_err(path, e))?;
        }
        let ly = y0 + bar_h + 20;
        if o.chosen.is_some() {
            root.draw(&PathElement::new(
                vec![(x0, ly), (x0 + 18, ly)],
                RGBColor(255, 0, 200).stroke_width(4),
            ))
            .map_err(|e| io_err(path, e))?;
            root.draw(&Text::new(
                "chosen",
                (x0 + 24, ly - 7),
                (FAMILY, 13).into_font().color(&BLACK),
            ))
            .map_err(|e| io_err(path, e))?;
        }
        root.draw(&Text::new(
            format!("top {} of {}", order.len(), o.candidates.len()),
            (mw as i32 + 6, ly + 16),
            (FAMILY, 12).into_font().color(&BLACK),
        ))
        .map_err(|e| io_err(path, e))?;
        root.present().map_err(|e| io_err(path, e))?;
    }
    image::RgbImage::from_raw(w, ht, buf)
        .ok_or_else(|| Error::invalid("grasp overlay", "buffer size"))?
        .save(path)
        .map_err(|e| io_err(path, e))
}
