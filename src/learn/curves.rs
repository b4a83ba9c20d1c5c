//! `curves.png` of a training run (redrawn at each checkpoint) and the overlay of several
//! runs (`pushgrasp plot`): grasp success over a moving window of actions (VPG's training
//! plot), the success of grasps that follow a push, and actions per cleared scene.

use std::path::Path;

use super::log::{LogLine, WINDOW};
use crate::error::Result;
use crate::outcome::PrimitiveKind;
use crate::plot::{lines, Labels, Series};

/// Points (action, %) of the success rate of the grasps among the last `window` actions that
/// pass `keep`, one point per action once a grasp has been seen.
fn rolling(log: &[LogLine], window: usize, keep: impl Fn(&LogLine) -> bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let (mut n, mut ok) = (0usize, 0usize);
    let counts = |l: &LogLine| l.primitive == PrimitiveKind::Grasp && keep(l);
    for (i, l) in log.iter().enumerate() {
        if counts(l) {
            n += 1;
            ok += (l.grasped == Some(true)) as usize;
        }
        if i >= window {
            let old = &log[i - window];
            if counts(old) {
                n -= 1;
                ok -= (old.grasped == Some(true)) as usize;
            }
        }
        if n > 0 {
            out.push((l.action as f64 + 1.0, 100.0 * ok as f64 / n as f64));
        }
    }
    out
}

/// Actions per cleared scene, one point per cleared scene (at the action that cleared it).
fn per_cleared(log: &[LogLine]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut since = 0usize;
    for l in log {
        since += 1;
        if let Some(end) = &l.scene_end {
            if end == "cleared" {
                out.push((l.action as f64 + 1.0, since as f64));
            }
            since = 0;
        }
    }
    out
}

/// Draws one run's curves into `path`.
pub fn draw(log: &[LogLine], path: &Path, name: &str) -> Result<()> {
    overlay(&[(name.to_string(), log.to_vec())], path)
}

/// Draws several runs' curves into `path` (grasp success, and for a single run push-then-grasp
/// success, on a 0–100 % chart; actions per cleared scene in `<stem>-scenes.png`).
pub fn overlay(runs: &[(String, Vec<LogLine>)], path: &Path) -> Result<()> {
    let mut rates = Vec::new();
    for (name, log) in runs {
        rates.push(Series {
            name: format!("{name}: grasp success ({WINDOW}-action window)"),
            points: rolling(log, WINDOW, |_| true),
        });
        // One run: also the grasps right after a push (the push policy's effect); several:
        // grasp success alone, one line per run, so the runs stay apart.
        if runs.len() == 1 {
            rates.push(Series {
                name: format!("{name}: grasps right after a push"),
                points: rolling(log, WINDOW, |l| l.after_push),
            });
        }
    }
    lines(
        path,
        &Labels {
            title: "Training: grasp success",
            x: "actions",
            y: "success, %",
        },
        &rates,
        Some((0.0, 100.0)),
        (900, 480),
    )?;
    let scenes: Vec<Series> = runs
        .iter()
        .map(|(name, log)| Series {
            name: format!("{name}: actions per cleared scene"),
            points: per_cleared(log),
        })
        .collect();
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("curves");
    lines(
        &path.with_file_name(format!("{stem}-scenes.png")),
        &Labels {
            title: "Training: actions per cleared scene",
            x: "actions",
            y: "actions per cleared scene",
        },
        &scenes,
        None,
        (900, 400),
    )
}
