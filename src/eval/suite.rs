//! Suites of trials (DESIGN.md "Suites").

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::config::Config;
use crate::env::SceneSpec;
use crate::error::{Error, Result};
use crate::sim::scene::load_arrangement;
use crate::sim::ShapeSet;

/// A suite.
#[derive(Clone, Debug, PartialEq)]
pub enum Suite {
    /// `random`: N objects from the training or test shapes.
    Random { shapes: ShapeSet, objects: usize },
    /// `fewer`: N = 1..9 objects of the training shapes (the paper's Fig. 4).
    Fewer,
    /// `adversarial`: the project's packed arrangements (`assets/cases/adversarial`).
    Adversarial,
    /// `ycb`: N YCB objects drawn without replacement.
    Ycb { objects: usize },
    /// `cases:DIR`: every arrangement file in a directory.
    Cases(PathBuf),
}

/// One trial to run.
#[derive(Clone, Debug)]
pub struct TrialSpec {
    pub index: usize,
    pub label: String,
    pub scene: SceneSpec,
}

/// The project's adversarial arrangements.
pub fn adversarial_dir() -> Result<PathBuf> {
    crate::assets::path("cases/adversarial")
}

impl Suite {
    /// Parses `random`, `fewer`, `adversarial`, `ycb` or `cases:DIR`.
    pub fn parse(name: &str, objects: usize, shapes: ShapeSet) -> Result<Suite> {
        Ok(match name {
            "random" => Suite::Random { shapes, objects },
            "fewer" => Suite::Fewer,
            "adversarial" => Suite::Adversarial,
            "ycb" => Suite::Ycb { objects },
            s if s.starts_with("cases:") => Suite::Cases(PathBuf::from(&s[6..])),
            other => {
                return Err(Error::invalid(
                    "suite",
                    format!(
                        "unknown suite '{other}': use random, fewer, adversarial, ycb or cases:DIR"
                    ),
                ))
            }
        })
    }

    /// Its name in records.
    pub fn name(&self) -> String {
        match self {
            Suite::Random { shapes, objects } => format!(
                "random:{}:{objects}",
                if *shapes == ShapeSet::Train {
                    "train"
                } else {
                    "test"
                }
            ),
            Suite::Fewer => "fewer".into(),
            Suite::Adversarial => "adversarial".into(),
            Suite::Ycb { objects } => format!("ycb:{objects}"),
            Suite::Cases(d) => format!("cases:{}", d.display()),
        }
    }

    /// The trials: `per` of each scene (arrangements are loaded and checked here).
    pub fn trials(&self, per: usize, mesh_dir: &Path, cfg: &Config) -> Result<Vec<TrialSpec>> {
        if let Suite::Random { objects, .. } | Suite::Ycb { objects } = self {
            crate::sim::scene::check_count(*objects, cfg)?;
        }
        let mut out = Vec::new();
        let mut push = |label: String, scene: SceneSpec| {
            let index = out.len();
            out.push(TrialSpec {
                index,
                label,
                scene,
            });
        };
        match self {
            Suite::Random { shapes, objects } => (0..per).for_each(|_| {
                push(
                    self.name(),
                    SceneSpec::Random {
                        set: *shapes,
                        n: *objects,
                    },
                )
            }),
            Suite::Ycb { objects } => (0..per).for_each(|_| {
                push(
                    self.name(),
                    SceneSpec::Random {
                        set: ShapeSet::Ycb,
                        n: *objects,
                    },
                )
            }),
            Suite::Fewer => {
                for n in 1..=9 {
                    for _ in 0..per {
                        push(
                            format!("fewer:{n}"),
                            SceneSpec::Random {
                                set: ShapeSet::Train,
                                n,
                            },
                        );
                    }
                }
            }
            Suite::Adversarial | Suite::Cases(_) => {
                let dir = match self {
                    Suite::Cases(d) => d.clone(),
                    _ => adversarial_dir()?,
                };
                let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
                    .map_err(|e| Error::io(&dir, e))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| {
                        matches!(
                            p.extension().and_then(|e| e.to_str()),
                            Some("json") | Some("txt")
                        )
                    })
                    .collect();
                files.sort();
                if files.is_empty() {
                    return Err(Error::invalid(
                        "case directory",
                        format!("{} has no .json or .txt arrangement files", dir.display()),
                    ));
                }
                for f in files {
                    let a = Arc::new(load_arrangement(&f, mesh_dir, cfg)?);
                    let label = f
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    for _ in 0..per {
                        push(label.clone(), SceneSpec::Arrangement(a.clone()));
                    }
                }
            }
        }
        Ok(out)
    }
}
