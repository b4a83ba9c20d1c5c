//! `trials.png`: per trial, its actions, held grasps, objects picked and objects lost, with
//! how it ended under its number (the plot helper: title, axes, legend).

use std::path::Path;

use super::metrics::TrialResult;
use crate::error::Result;
use crate::plot::{grouped_bars, Group, Labels};

/// Writes the per-trial chart.
pub fn per_trial(trials: &[TrialResult], path: &Path) -> Result<()> {
    let groups: Vec<Group> = trials
        .iter()
        .map(|t| Group {
            label: format!("#{}", t.index),
            values: vec![
                t.actions as f64,
                t.grasp_successes as f64,
                t.picked as f64,
                t.lost as f64,
            ],
            mark: Some(if t.completed {
                "done".into()
            } else {
                t.ended.to_string()
            }),
        })
        .collect();
    let width = (110 * trials.len() as u32 + 160).clamp(480, 2400);
    grouped_bars(
        path,
        &Labels {
            title: &format!(
                "Trials ({} of {} completed)",
                trials.iter().filter(|t| t.completed).count(),
                trials.len()
            ),
            x: "trial (and how it ended)",
            y: "count",
        },
        &["actions", "held grasps", "objects picked", "objects lost"],
        &groups,
        (width, 360),
    )
}
