//! Scene change between two depth heightmaps, through OpenCV (VPG's push-change test).

use crate::error::{Error, Result};
use crate::ffi::opencv as ffi;

/// Thresholds of the push-change test (DESIGN.md "Parameters"); the config's `[change]`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChangeTest {
    /// A pixel changed when |Δ depth| exceeds this, m. Default 0.01.
    pub min_delta_m: f32,
    /// ... and stays below this (larger jumps are noise or a fallen object), m. Default 0.3.
    pub max_delta_m: f32,
    /// The scene changed when more than this many pixels changed. Default 300.
    pub min_pixels: u64,
}

impl Default for ChangeTest {
    fn default() -> Self {
        Self {
            min_delta_m: 0.01,
            max_delta_m: 0.3,
            min_pixels: 300,
        }
    }
}

/// The outcome of a change test.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Change {
    /// Pixels whose depth changed within the thresholds.
    pub changed_pixels: u64,
    /// Whether more than `min_pixels` changed.
    pub changed: bool,
    /// How many fewer pixels stand higher than `min_delta_m` after than before: the
    /// footprint the step took out of view (an object binned, or pushed out of the workspace
    /// or over its edge); 0 when the footprint grew.
    pub vanished_pixels: u64,
}

impl ChangeTest {
    /// Checks the `[change]` section.
    pub fn validate(&self, o: &str) -> Result<()> {
        if !(self.min_delta_m.is_finite()
            && self.min_delta_m >= 0.0
            && self.max_delta_m > self.min_delta_m
            && self.max_delta_m.is_finite())
        {
            return Err(crate::config::bad(
                o,
                "change.min_delta_m",
                "need 0 <= min_delta_m < max_delta_m",
            ));
        }
        Ok(())
    }

    /// Compares two row-major depth images of `rows × cols`, m.
    pub fn compare(
        &self,
        before: &[f32],
        after: &[f32],
        rows: usize,
        cols: usize,
    ) -> Result<Change> {
        let n = ffi::count_changed(
            before,
            after,
            rows as i32,
            cols as i32,
            self.min_delta_m,
            self.max_delta_m,
        )
        .map_err(Error::opencv)?;
        let occupied = |d: &[f32]| d.iter().filter(|&&v| v > self.min_delta_m).count() as u64;
        Ok(Change {
            changed_pixels: n,
            changed: n > self.min_pixels,
            vanished_pixels: occupied(before).saturating_sub(occupied(after)),
        })
    }

    /// The change mask: 255 where a pixel changed, 0 elsewhere.
    pub fn mask(&self, before: &[f32], after: &[f32], rows: usize, cols: usize) -> Result<Vec<u8>> {
        ffi::change_mask(
            before,
            after,
            rows as i32,
            cols as i32,
            self.min_delta_m,
            self.max_delta_m,
        )
        .map_err(Error::opencv)
    }
}
