//! The replay memory: every trained transition on disk under `RUN/replay/`, crash-safe —
//! one PNG pair per transition (colour RGB8; depth as 16-bit grey in 0.1 mm, as VPG keeps
//! PNG heightmaps) written before its line is appended to `index.jsonl` (append-only; a torn
//! last line is dropped on resume). VPG's prioritised re-training (DESIGN.md "VPG replay"):
//! after each online update, one past sample of the same primitive with the other outcome,
//! chosen among them by surprise |Q − label| with a power-law bias toward the most surprising.

use rand::Rng;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::config::Workspace;
use crate::error::{Error, Result};
use crate::grasp::FEATURE_LEN;
use crate::outcome::PrimitiveKind;
use crate::perception::heightmap::Heightmap;
use crate::rng::Stream;

/// What was executed, as training needs it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Executed {
    /// A push from `pixel` along rotation `rotation`.
    Push {
        pixel: (usize, usize),
        rotation: usize,
    },
    /// A grasp of a candidate with these features, its centre at `pixel`.
    Grasp {
        features: Vec<f32>,
        pixel: (usize, usize),
    },
    /// VPG's top-down grasp at `pixel`, closing along rotation `rotation`.
    GraspTopDown {
        pixel: (usize, usize),
        rotation: usize,
    },
}

/// One transition's record (a line of `index.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// The action's number in the run (0-based).
    pub action: u64,
    pub primitive: PrimitiveKind,
    pub executed: Executed,
    /// The training label (grasp: 1 held / 0; push: r + γ·V(s′), 0 when nothing changed).
    pub label: f32,
    /// The reward the transition earned.
    pub reward: f32,
    /// The outcome class replay pairs on: grasp held, push changed the scene.
    pub success: bool,
    /// The Q the net gave the action when it was chosen.
    pub predicted: f32,
}

/// The replay memory of a run.
pub struct Replay {
    dir: PathBuf,
    pub entries: Vec<Entry>,
    /// |Q − label| per entry, updated when an entry is re-trained.
    pub surprise: Vec<f32>,
    /// Bytes written so far (images and index).
    pub bytes: u64,
    /// Refuse to grow past this many bytes.
    pub cap_bytes: u64,
    /// Workspace and resolution of the stored heightmaps.
    workspace: Workspace,
    resolution: f64,
}

fn png_err(path: &Path, e: image::ImageError) -> Error {
    Error::invalid(format!("replay image {}", path.display()), e.to_string())
}

impl Replay {
    /// The replay memory under `dir` (created), empty.
    pub fn create(
        dir: &Path,
        cap_bytes: u64,
        workspace: Workspace,
        resolution: f64,
    ) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        Ok(Self {
            dir: dir.into(),
            entries: Vec::new(),
            surprise: Vec::new(),
            bytes: 0,
            cap_bytes,
            workspace,
            resolution,
        })
    }

    /// Re-opens the memory under `dir`, keeping the first `keep` entries of its index (those of
    /// the checkpoint; later lines and a torn last line are cut off the file) with the
    /// checkpoint's surprise values.
    pub fn open(
        dir: &Path,
        keep: usize,
        actions: u64,
        surprise: Vec<f32>,
        cap_bytes: u64,
        workspace: Workspace,
        resolution: f64,
    ) -> Result<Self> {
        let index = dir.join("index.jsonl");
        let text = std::fs::read_to_string(&index).unwrap_or_default();
        let mut entries = Vec::new();
        let mut kept_bytes = 0usize;
        for (k, line) in text.split_inclusive('\n').enumerate() {
            if entries.len() == keep {
                break;
            }
            if !line.ends_with('\n') {
                break; // a torn last line
            }
            let e: Entry = serde_json::from_str(line).map_err(|e| Error::SceneFile {
                path: index.clone(),
                line: k + 1,
                reason: e.to_string(),
            })?;
            entries.push(e);
            kept_bytes += line.len();
        }
        if entries.len() < keep || surprise.len() != keep {
            return Err(Error::invalid(
                format!("replay index {}", index.display()),
                format!(
                    "the checkpoint expects {keep} entries, the index holds {} complete lines (surprise values: {})",
                    entries.len(),
                    surprise.len()
                ),
            ));
        }
        cut_file(&index, kept_bytes as u64)?;
        let mut bytes = kept_bytes as u64;
        for e in &entries {
            for p in [
                Self::color_path(dir, e.action),
                Self::depth_path(dir, e.action),
            ] {
                if !p.exists() {
                    return Err(Error::invalid(
                        format!("replay {}", dir.display()),
                        format!("{} is missing", p.display()),
                    ));
                }
            }
        }
        // Every image staged before the checkpoint (labelled or pending) counts.
        for a in 0..actions {
            for p in [Self::color_path(dir, a), Self::depth_path(dir, a)] {
                bytes += std::fs::metadata(&p).map_or(0, |m| m.len());
            }
        }
        Ok(Self {
            dir: dir.into(),
            entries,
            surprise,
            bytes,
            cap_bytes,
            workspace,
            resolution,
        })
    }

    fn color_path(dir: &Path, action: u64) -> PathBuf {
        dir.join(format!("{action:06}.color.png"))
    }
    fn depth_path(dir: &Path, action: u64) -> PathBuf {
        dir.join(format!("{action:06}.depth.png"))
    }

    /// Writes the heightmaps of action `action` (before it is labelled: a checkpoint's pending
    /// transition reads them back on resume).
    pub fn stage(&mut self, action: u64, h: &Heightmap) -> Result<()> {
        if self.bytes > self.cap_bytes {
            return Err(Error::invalid(
                format!("replay {}", self.dir.display()),
                format!(
                    "holds {:.1} MB, over its cap of {:.1} MB (train.replay_cap_mb): raise the cap or start a new run",
                    self.bytes as f64 / 1e6,
                    self.cap_bytes as f64 / 1e6
                ),
            ));
        }
        let (w, hgt) = (h.cols as u32, h.rows as u32);
        let rgb: Vec<u8> = h.colors.iter().flatten().copied().collect();
        let cp = Self::color_path(&self.dir, action);
        image::RgbImage::from_raw(w, hgt, rgb)
            .ok_or_else(|| Error::invalid("replay image", "colour buffer size"))?
            .save(&cp)
            .map_err(|e| png_err(&cp, e))?;
        let depth: Vec<u16> = h
            .filled(0.0)
            .iter()
            .map(|v| (v.max(0.0) * 1e4).round().min(65535.0) as u16)
            .collect();
        let dp = Self::depth_path(&self.dir, action);
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, hgt, depth)
            .ok_or_else(|| Error::invalid("replay image", "depth buffer size"))?
            .save(&dp)
            .map_err(|e| png_err(&dp, e))?;
        for p in [&cp, &dp] {
            self.bytes += std::fs::metadata(p).map_err(|e| Error::io(p, e))?.len();
        }
        Ok(())
    }

    /// Appends a labelled transition (its heightmaps staged before) to the index.
    pub fn push(&mut self, entry: Entry) -> Result<()> {
        let mut line = serde_json::to_string(&entry)
            .map_err(|e| Error::invalid("replay entry", e.to_string()))?;
        line.push('\n');
        let index = self.dir.join("index.jsonl");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&index)
            .map_err(|e| Error::io(&index, e))?;
        f.write_all(line.as_bytes())
            .map_err(|e| Error::io(&index, e))?;
        self.bytes += line.len() as u64;
        self.surprise.push((entry.predicted - entry.label).abs());
        self.entries.push(entry);
        Ok(())
    }

    /// The stored heightmaps of entry `k`.
    pub fn heightmap(&self, k: usize) -> Result<Heightmap> {
        self.staged(self.entries[k].action)
    }

    /// The heightmaps staged for action `action`, as stored (depth to 0.1 mm, empty = 0).
    pub fn staged(&self, action: u64) -> Result<Heightmap> {
        let cp = Self::color_path(&self.dir, action);
        let dp = Self::depth_path(&self.dir, action);
        let c = image::open(&cp).map_err(|err| png_err(&cp, err))?.to_rgb8();
        let d = image::open(&dp)
            .map_err(|err| png_err(&dp, err))?
            .to_luma16();
        if c.dimensions() != d.dimensions() {
            return Err(Error::invalid(
                format!("replay images {}", cp.display()),
                "colour and depth sizes differ",
            ));
        }
        let (cols, rows) = (c.width() as usize, c.height() as usize);
        Ok(Heightmap {
            rows,
            cols,
            resolution: self.resolution,
            workspace: self.workspace,
            heights: d.pixels().map(|p| p.0[0] as f32 * 1e-4).collect(),
            colors: c.pixels().map(|p| p.0).collect(),
        })
    }

    /// VPG's prioritised choice: among the entries of `primitive` whose outcome differs from
    /// `success`, sorted by surprise (ascending), the one at ⌊√u·(n − 1)⌉ for u uniform
    /// (numpy's power(2) law: the most surprising are the likeliest).
    pub fn sample(
        &self,
        primitive: PrimitiveKind,
        success: bool,
        rng: &mut Stream,
    ) -> Option<usize> {
        let mut pool: Vec<usize> = (0..self.entries.len())
            .filter(|&k| {
                self.entries[k].primitive == primitive && self.entries[k].success != success
            })
            .collect();
        if pool.is_empty() {
            return None;
        }
        pool.sort_by(|a, b| {
            self.surprise[*a]
                .total_cmp(&self.surprise[*b])
                .then(a.cmp(b))
        });
        let u: f64 = rng.gen();
        let i = (u.sqrt() * (pool.len() - 1) as f64).round() as usize;
        Some(pool[i.min(pool.len() - 1)])
    }

    /// Features of a stored grasp, checked.
    pub fn features(e: &Entry) -> Result<&[f32]> {
        match &e.executed {
            Executed::Grasp { features, .. } if features.len() == FEATURE_LEN => Ok(features),
            Executed::Grasp { features, .. } => Err(Error::invalid(
                format!("replay entry {}", e.action),
                format!(
                    "{} grasp features, this build uses {FEATURE_LEN}",
                    features.len()
                ),
            )),
            Executed::Push { .. } | Executed::GraspTopDown { .. } => Err(Error::invalid(
                format!("replay entry {}", e.action),
                "a push has no grasp features",
            )),
        }
    }
}

/// Truncates `path` to `len` bytes (a missing file is left missing when `len` is 0).
pub fn cut_file(path: &Path, len: u64) -> Result<()> {
    match std::fs::OpenOptions::new().write(true).open(path) {
        Ok(f) => f.set_len(len).map_err(|e| Error::io(path, e)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && len == 0 => Ok(()),
        Err(e) => Err(Error::io(path, e)),
    }
}
