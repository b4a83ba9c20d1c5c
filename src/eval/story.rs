//! `story/trial_NNNNN.png`: a trial as a strip of panels, one per action, for a person to read
//! (the demo writes one per trial; `eval --story` on request). Each panel is the colour
//! heightmap the policy saw, with the action it chose drawn on it — a grasp as its closing
//! segment with the two fingers, a push as an arrow over its stroke — green where the action
//! did what it was for (the grasp held, the push moved something), red where it did not, and
//! a caption: the step, the primitive and its outcome, the policy's score, the objects left.
//! The title is the trial's summary.

use plotters::prelude::*;
use std::path::Path;

use super::metrics::TrialResult;
use crate::error::{Error, Result};
use crate::outcome::PrimitiveKind;
use crate::perception::heightmap::Heightmap;
use crate::plot::{init_font, FAMILY};
use crate::policy::{Action, Observation};

/// Heightmap pixels to picture pixels.
const SCALE: f64 = 1.5;
/// Panels per row.
const COLUMNS: usize = 4;
const CAPTION: u32 = 24;
const TITLE: u32 = 52;
const GOOD: RGBColor = RGBColor(0, 200, 60);
const BAD: RGBColor = RGBColor(230, 30, 30);

/// An executed action in words, and whether it did what it was for: "grasp → held",
/// "push → moved things", …
pub fn outcome_words(
    primitive: PrimitiveKind,
    grasped: Option<bool>,
    changed: bool,
) -> (&'static str, bool) {
    match (primitive, grasped) {
        (PrimitiveKind::Grasp, Some(true)) => ("grasp → held", true),
        (PrimitiveKind::Grasp, _) => ("grasp → missed", false),
        (_, _) if changed => ("push → moved things", true),
        _ => ("push → changed nothing", false),
    }
}

/// What a panel draws over its heightmap (world coordinates, m).
#[derive(Clone, Debug)]
enum Mark {
    /// The fingers' segment: centre ± closing · width / 2.
    Grasp {
        centre: [f64; 2],
        closing: [f64; 2],
        width: f64,
    },
    /// The stroke from its start.
    Push { start: [f64; 2], end: [f64; 2] },
}

struct Panel {
    heightmap: Heightmap,
    mark: Option<Mark>,
    caption: String,
    good: bool,
}

/// The panels of one trial, gathered action by action.
pub struct Story {
    panels: Vec<Panel>,
    strokes: crate::control::params::Strokes,
    topdown_width: f64,
}

/// What happened when an action ran, for its caption.
pub struct Happened {
    pub primitive: PrimitiveKind,
    pub grasped: Option<bool>,
    pub changed: bool,
    pub score: f64,
    pub binned: usize,
    pub lost: usize,
    pub objects_left: usize,
}

impl Story {
    /// An empty story; pushes are drawn as long as `cfg`'s strokes, top-down grasps as wide
    /// as its `control.topdown_grasp_width_m`.
    pub fn new(cfg: &crate::config::Config) -> Self {
        Self {
            panels: Vec::new(),
            strokes: cfg.control.strokes(&cfg.workspace),
            topdown_width: cfg.control.topdown_grasp_width_m,
        }
    }

    /// Adds the panel of an action chosen on `obs`.
    pub fn record(&mut self, obs: &Observation, action: &Action, h: &Happened) {
        let hm = &obs.heightmap;
        let theta = |k: usize| std::f64::consts::TAU * k as f64 / obs.rotations.max(1) as f64;
        let mark = match *action {
            Action::Grasp { candidate } => obs.candidates.get(candidate).map(|g| {
                let t = g.pose.translation.vector;
                let c = g.closing();
                let flat = (c.x * c.x + c.y * c.y).sqrt().max(1e-9);
                Mark::Grasp {
                    centre: [t.x, t.y],
                    closing: [c.x / flat, c.y / flat],
                    // A closing axis seen end-on (a side grasp across the view) is drawn as
                    // short as it looks from above.
                    width: g.width * flat,
                }
            }),
            Action::Push { pixel, rotation } => {
                let [x, y] = hm.world_of(pixel.0, pixel.1);
                let th = theta(rotation);
                let len = self.strokes.length(x, y, th);
                Some(Mark::Push {
                    start: [x, y],
                    end: [x + th.cos() * len, y + th.sin() * len],
                })
            }
            Action::GraspTopDown { pixel, rotation } => {
                let th = theta(rotation);
                Some(Mark::Grasp {
                    centre: hm.world_of(pixel.0, pixel.1),
                    closing: [th.cos(), th.sin()],
                    width: self.topdown_width,
                })
            }
        };
        let (words, good) = outcome_words(h.primitive, h.grasped, h.changed);
        let mut caption = format!(
            "{}: {words}, score {:.2}, {} left",
            self.panels.len() + 1,
            h.score,
            h.objects_left
        );
        if h.binned > 1 {
            caption += &format!(", {} binned", h.binned);
        }
        if h.lost > 0 {
            caption += &format!(", {} LOST", h.lost);
        }
        self.panels.push(Panel {
            heightmap: hm.clone(),
            mark,
            caption,
            good,
        });
    }

    /// Writes the strip to `path`, titled with `trial`'s summary.
    pub fn write(&self, trial: &TrialResult, path: &Path) -> Result<()> {
        init_font()?;
        let io = |e: &dyn std::fmt::Display| Error::Io {
            path: path.into(),
            error: std::io::Error::other(e.to_string()),
        };
        let (rows, cols) = self
            .panels
            .first()
            .map_or((224, 224), |p| (p.heightmap.rows, p.heightmap.cols));
        let (pw, ph) = panel_size(rows, cols);
        let (w, ht) = picture_size(self.panels.len(), rows, cols);
        let origin = |k: usize| {
            (
                (k % COLUMNS) as u32 * (pw + 6),
                TITLE + (k / COLUMNS) as u32 * (ph + CAPTION + 6),
            )
        };
        let mut buf = vec![255u8; (w * ht * 3) as usize];
        for (k, p) in self.panels.iter().enumerate() {
            let (ox, oy) = origin(k);
            blit(&p.heightmap, &mut buf, w, (ox, oy + CAPTION), (pw, ph));
        }
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, ht)).into_drawing_area();
            let end = if trial.completed {
                "cleared".to_string()
            } else {
                trial.ended.to_string()
            };
            root.draw(&Text::new(
                format!(
                    "Trial {} ({}): {} objects, {} actions, {} held grasps, {} picked, {} lost — {end}",
                    trial.index,
                    trial.scene,
                    trial.objects,
                    trial.actions,
                    trial.grasp_successes,
                    trial.picked,
                    trial.lost
                ),
                (6, 8),
                (FAMILY, 18).into_font().color(&BLACK),
            ))
            .map_err(|e| io(&e))?;
            root.draw(&Text::new(
                "bar with end marks: a grasp's fingers; arrow: a push's stroke; \
                 green: held, or moved something; red: missed, or changed nothing",
                (6, 32),
                (FAMILY, 12).into_font().color(&BLACK),
            ))
            .map_err(|e| io(&e))?;
            for (k, p) in self.panels.iter().enumerate() {
                let (ox, oy) = origin(k);
                root.draw(&Text::new(
                    p.caption.clone(),
                    (ox as i32 + 2, oy as i32 + 4),
                    (FAMILY, 13)
                        .into_font()
                        .color(&if p.good { BLACK } else { BAD }),
                ))
                .map_err(|e| io(&e))?;
                let hm = &p.heightmap;
                let to_px = |[x, y]: [f64; 2]| -> (i32, i32) {
                    (
                        ox as i32 + ((x - hm.workspace.x[0]) / hm.resolution * SCALE) as i32,
                        (oy + CAPTION) as i32
                            + ((y - hm.workspace.y[0]) / hm.resolution * SCALE) as i32,
                    )
                };
                let colour = if p.good { GOOD } else { BAD };
                let line = |a, b, width| {
                    root.draw(&PathElement::new(vec![a, b], BLACK.stroke_width(width + 3)))?;
                    root.draw(&PathElement::new(vec![a, b], colour.stroke_width(width)))
                };
                match &p.mark {
                    Some(Mark::Grasp {
                        centre,
                        closing,
                        width,
                    }) => {
                        let half = width / 2.0 + 0.005;
                        let at = |s: f64| [centre[0] + closing[0] * s, centre[1] + closing[1] * s];
                        line(to_px(at(-half)), to_px(at(half)), 2).map_err(|e| io(&e))?;
                        let across = [-closing[1] * 0.008, closing[0] * 0.008];
                        for s in [-half, half] {
                            let f = at(s);
                            line(
                                to_px([f[0] - across[0], f[1] - across[1]]),
                                to_px([f[0] + across[0], f[1] + across[1]]),
                                3,
                            )
                            .map_err(|e| io(&e))?;
                        }
                    }
                    Some(Mark::Push { start, end }) => {
                        let (a, b) = (to_px(*start), to_px(*end));
                        line(a, b, 3).map_err(|e| io(&e))?;
                        root.draw(&Circle::new(b, 5, colour.filled()))
                            .map_err(|e| io(&e))?;
                        root.draw(&Circle::new(a, 3, BLACK.filled()))
                            .map_err(|e| io(&e))?;
                    }
                    None => {}
                }
            }
            root.present().map_err(|e| io(&e))?;
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        image::RgbImage::from_raw(w, ht, buf)
            .ok_or_else(|| Error::invalid("story picture", "buffer size"))?
            .save(path)
            .map_err(|e| io(&e))
    }
}

/// One panel's picture of a `rows` × `cols` heightmap.
fn panel_size(rows: usize, cols: usize) -> (u32, u32) {
    ((cols as f64 * SCALE) as u32, (rows as f64 * SCALE) as u32)
}

/// The size of a story of `panels` actions on `rows` × `cols` heightmaps, pixels: four
/// panels to a row under the title, each with its caption above it.
pub fn picture_size(panels: usize, rows: usize, cols: usize) -> (u32, u32) {
    let (pw, ph) = panel_size(rows, cols);
    let across = panels.clamp(1, COLUMNS) as u32;
    let down = panels.div_ceil(COLUMNS).max(1) as u32;
    (
        (across * (pw + 6)).max(560),
        TITLE + down * (ph + CAPTION + 6),
    )
}

/// Copies `h`'s colours (its heights in grey when it has none), scaled to `size`, into the
/// RGB buffer `buf` of width `w` at `at`. Pixels no point fell on (the thin gaps between the
/// cameras' rays, the shadows behind objects) take the colour of the nearest filled pixel to
/// their left in the row (to their right at the row's start), for the eye only.
fn blit(h: &Heightmap, buf: &mut [u8], w: u32, at: (u32, u32), size: (u32, u32)) {
    let has_colour = h.colors.iter().any(|c| *c != [0, 0, 0]);
    let colour = |i: usize| {
        if has_colour {
            h.colors[i]
        } else {
            let v = (h.heights[i].max(0.0) * 2000.0).min(255.0) as u8;
            [v, v, v]
        }
    };
    let mut shown = vec![[255u8; 3]; h.rows * h.cols];
    for r in 0..h.rows {
        let row = r * h.cols..(r + 1) * h.cols;
        let first = row.clone().find(|&i| h.heights[i].is_finite());
        let mut last = first.map(colour);
        for i in row {
            if h.heights[i].is_finite() {
                last = Some(colour(i));
            }
            shown[i] = last.unwrap_or([255, 255, 255]);
        }
    }
    for y in 0..size.1 {
        for x in 0..size.0 {
            let (r, c) = (
                ((y as f64 / SCALE) as usize).min(h.rows - 1),
                ((x as f64 / SCALE) as usize).min(h.cols - 1),
            );
            let k = (((y + at.1) * w + x + at.0) * 3) as usize;
            buf[k..k + 3].copy_from_slice(&shown[r * h.cols + c]);
        }
    }
}
