//! Per-step pictures of a trial (`eval --save-images DIR`, as VPG saves its own): the colour
//! heightmap, the candidates coloured by the policy's score with the chosen one marked, and —
//! for a learned policy — the push Q map of the chosen push's rotation (or of the best push's
//! when a grasp was chosen), with the push start marked.

use std::path::Path;

use crate::error::{Error, Result};
use crate::grasp::overlay::{draw, viridis, Overlay};
use crate::perception::images::write_heightmap_color;
use crate::policy::QValues;
use crate::policy::{Action, Decision, Observation};

/// Writes step `k`'s pictures under `dir` (created); returns their paths.
pub fn step_images(
    dir: &Path,
    k: usize,
    obs: &Observation,
    d: &Decision,
    q: Option<&QValues>,
) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let name = |what: &str| dir.join(format!("step_{k:03}_{what}.png"));
    let mut written = vec![name("heightmap"), name("candidates")];
    write_heightmap_color(&obs.heightmap, &written[0])?;
    let (scores, score_name): (Vec<f64>, &str) = match q {
        Some(q) if q.grasp.len() == obs.candidates.len() => {
            (q.grasp.iter().map(|v| *v as f64).collect(), "grasp Q")
        }
        _ => (
            obs.candidates.iter().map(|g| g.quality).collect(),
            "antipodal quality",
        ),
    };
    let chosen = match d.action {
        Action::Grasp { candidate } => Some(candidate),
        _ => None,
    };
    let title = format!("step {k}: {}", describe(&d.action, d.score));
    draw(
        &Overlay {
            heightmap: &obs.heightmap,
            candidates: &obs.candidates,
            scores: &scores,
            score_name,
            chosen,
            top: 100,
            title: &title,
        },
        &written[1],
    )?;
    if let Some(q) = q {
        let (pixel, rotation) = match d.action {
            Action::Push { pixel, rotation } => (Some(pixel), rotation),
            _ => q.best_push().map_or((None, 0), |(p, r, _)| (Some(p), r)),
        };
        let path = name(&format!("push_q_rot{rotation:02}"));
        push_map(q, rotation, pixel, &path)?;
        written.push(path);
    }
    Ok(written)
}

/// A decision in words.
pub fn describe(a: &Action, score: f64) -> String {
    match a {
        Action::Push { pixel, rotation } => {
            format!("push at {pixel:?}, rotation {rotation} (score {score:.3})")
        }
        Action::Grasp { candidate } => format!("grasp candidate {candidate} (score {score:.3})"),
        Action::GraspTopDown { pixel, rotation } => {
            format!("top-down grasp at {pixel:?}, rotation {rotation} (score {score:.3})")
        }
    }
}

/// Writes [`push_map_image`] to `path`.
fn push_map(
    q: &QValues,
    rotation: usize,
    start: Option<(usize, usize)>,
    path: &Path,
) -> Result<()> {
    push_map_image(q, rotation, start)
        .save(path)
        .map_err(|e| Error::Io {
            path: path.into(),
            error: std::io::Error::other(e.to_string()),
        })
}

/// One rotation's Q map as a viridis image (its own min–max), disallowed starts darkened, the
/// push start as a white cross.
pub fn push_map_image(
    q: &QValues,
    rotation: usize,
    start: Option<(usize, usize)>,
) -> image::RgbImage {
    let n = q.rows * q.cols;
    let map = &q.push[rotation * n..(rotation + 1) * n];
    let (lo, hi) = map
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut img = image::RgbImage::new(q.cols as u32, q.rows as u32);
    for (i, v) in map.iter().enumerate() {
        let c = viridis(((v - lo) / span) as f64);
        let dim = if q.push_allowed(i, rotation) {
            1.0
        } else {
            0.35
        };
        let px = [c.0, c.1, c.2].map(|x| (x as f32 * dim) as u8);
        img.put_pixel((i % q.cols) as u32, (i / q.cols) as u32, image::Rgb(px));
    }
    if let Some((r, c)) = start {
        for d in -4i64..=4 {
            for (rr, cc) in [(r as i64 + d, c as i64), (r as i64, c as i64 + d)] {
                if rr >= 0 && cc >= 0 && (rr as usize) < q.rows && (cc as usize) < q.cols {
                    img.put_pixel(cc as u32, rr as u32, image::Rgb([255, 255, 255]));
                }
            }
        }
    }
    img
}
