//! The cell's second channel, beside the UDP servo link: the plant process's cameras and its
//! operator, over TCP on the same address. One JSON request per line (`info`, `status`, `drop`,
//! `clear`, `arrange`, `capture`), one JSON reply per line; a capture is answered twice — at once with the tick its camera fired at, then, rendered,
//! with a header line and the images' bytes (per camera: RGB, 3 bytes a pixel; then camera-frame
//! depth, little-endian f32 metres, in whole depth units, 0 = no return).
//!
//! The plant's loop owns the world: the channel's thread hands each request to it (through
//! [`CellJobs`]), the loop answers between two ticks, and rendering happens on the channel's
//! thread from the geometry captured at that tick — so the servo period never pays for it.
//! The controller's end, [`LinkCell`], is a [`Cell`]: the scripted run drives it as it drives
//! the simulated cell in its own process.

use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use crate::cell::{camera_frame, Cell, Develop, SceneOps};
use crate::config::Config;
use crate::control::Robot;
use crate::error::{Error, Result};
use crate::perception::camera::Camera;
use crate::perception::frames::{self, CameraFile};
use crate::perception::raster::{self, RgbdImage};
use crate::plant::SimPlant;
use crate::sim::RemovalReason;

/// A request on the cell channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// How the plant runs and its cameras' calibration.
    Info,
    /// The tick, the objects on the table and in the bin.
    Status,
    /// Drop object `index` of the seeded control scene `scene` (`objects` test-set objects).
    Drop {
        scene: u64,
        index: usize,
        objects: usize,
    },
    /// Clear the table.
    Clear,
    /// Clear the table and set out an arrangement file on the plant's side (`.json`, or VPG's
    /// `.txt` with its meshes under `mesh_dir`, default the file's directory), settled.
    Arrange {
        path: String,
        #[serde(default)]
        mesh_dir: Option<String>,
    },
    /// Trigger the cameras (all when `cameras` is empty).
    Capture {
        #[serde(default)]
        cameras: Vec<usize>,
    },
}

/// The plant's reply to every request but `info` (and the first reply to a capture).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reply {
    pub tick: u64,
    pub objects: usize,
    pub binned: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The reply to `info`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Info {
    pub lockstep: bool,
    pub dt_s: f64,
    pub seed: u64,
    pub depth_unit_m: f64,
    /// Calibration as `cameras.json` holds it (its file names unused here).
    pub cameras: Vec<CameraFile>,
}

/// One image of a capture, as the header line announces it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameHeader {
    pub camera: usize,
    pub width: usize,
    pub height: usize,
}

/// The header line before a capture's bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frames {
    pub tick: u64,
    pub frames: Vec<FrameHeader>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The loop's answer: the reply, and for a capture the geometry at that tick.
struct Done {
    reply: Reply,
    items: Option<Vec<raster::Item>>,
}

/// A request handed to the plant's loop (never `info`: the channel's thread answers that).
type Sent = (Request, mpsc::Sender<Done>);

/// The plant loop's side of the channel: requests waiting for the next tick boundary.
pub struct CellJobs {
    rx: mpsc::Receiver<Sent>,
    ops: SceneOps,
    cfg: Config,
}

impl CellJobs {
    /// Answers every waiting request against the plant (called between ticks; cheap when none
    /// waits).
    pub fn serve(&mut self, plant: &mut SimPlant) -> Result<()> {
        while let Ok((job, tx)) = self.rx.try_recv() {
            let mut items = None;
            let r: Result<()> = match job {
                Request::Info | Request::Status => Ok(()),
                Request::Drop {
                    scene,
                    index,
                    objects,
                } => self
                    .ops
                    .drop_object(&mut plant.world, &self.cfg, scene, index, objects),
                Request::Clear => plant.world.clear(RemovalReason::SceneReset),
                Request::Arrange { path, mesh_dir } => {
                    let path = std::path::PathBuf::from(path);
                    let meshes = mesh_dir.map(std::path::PathBuf::from).unwrap_or_else(|| {
                        path.parent()
                            .map(std::path::Path::to_path_buf)
                            .unwrap_or_default()
                    });
                    plant
                        .world
                        .clear(RemovalReason::SceneReset)
                        .and_then(|_| {
                            crate::sim::scene::load_arrangement(&path, &meshes, &self.cfg)
                        })
                        .and_then(|a| {
                            crate::sim::scene::place_and_settle(&mut plant.world, &a, &self.cfg)
                        })
                        .map(|_| ())
                }
                Request::Capture { .. } => {
                    raster::world_items(&plant.world).map(|i| items = Some(i))
                }
            };
            let reply = Reply {
                tick: plant.world.tick(),
                objects: plant.world.len(),
                binned: plant.binned.len(),
                error: r.err().map(|e| e.to_string()),
            };
            // The channel's thread may have gone (its controller hung up): nothing to answer.
            let _ = tx.send(Done { reply, items });
        }
        Ok(())
    }
}

/// The channel's thread (a TCP listener on the plant's address), stopped on drop.
pub struct CellServer {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub addr: SocketAddr,
}

impl Drop for CellServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn net(what: &str, e: std::io::Error) -> Error {
    Error::invalid(format!("cell channel: {what}"), e.to_string())
}

/// Opens the channel on `addr` (TCP; the UDP link's address) for a plant configured by `cfg`.
pub fn open(addr: SocketAddr, cfg: &Config, lockstep: bool) -> Result<(CellServer, CellJobs)> {
    let listener = TcpListener::bind(addr).map_err(|e| net(&format!("bind {addr}"), e))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| net("non-blocking", e))?;
    let addr = listener.local_addr().map_err(|e| net("address", e))?;
    let cams = crate::perception::cameras(&cfg.perception)?;
    let info = Info {
        lockstep,
        dt_s: cfg.sim.dt_s,
        seed: cfg.seed,
        depth_unit_m: cfg.perception.depth_unit_m,
        cameras: frames::describe(&cams),
    };
    let (tx, rx) = mpsc::channel::<Sent>();
    let stop = Arc::new(AtomicBool::new(false));
    let (stop2, cfg2) = (stop.clone(), cfg.clone());
    let thread = std::thread::spawn(move || {
        // One controller at a time; a later one may connect after it hangs up.
        while !stop2.load(Ordering::Relaxed) {
            match listener.accept() {
                Ok((stream, peer)) => {
                    if let Err(e) = session(stream, &info, &cams, &cfg2, &tx, &stop2) {
                        tracing::warn!(%peer, "cell channel: {e}");
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => {
                    tracing::warn!("cell channel: accept: {e}");
                    return;
                }
            }
        }
    });
    let jobs = CellJobs {
        rx,
        ops: SceneOps::default(),
        cfg: cfg.clone(),
    };
    Ok((
        CellServer {
            stop,
            thread: Some(thread),
            addr,
        },
        jobs,
    ))
}

/// Writes one JSON line.
fn send_line(w: &mut impl Write, v: &impl Serialize) -> Result<()> {
    let mut line =
        serde_json::to_vec(v).map_err(|e| Error::invalid("cell channel", e.to_string()))?;
    line.push(b'\n');
    w.write_all(&line).map_err(|e| net("send", e))
}

/// Writes one JSON line and sends it now.
fn reply(out: &mut impl Write, v: &impl Serialize) -> Result<()> {
    send_line(out, v)?;
    out.flush().map_err(|e| net("send", e))
}

/// Serves one controller until it hangs up (or the plant stops).
fn session(
    stream: TcpStream,
    info: &Info,
    cams: &[Camera],
    cfg: &Config,
    jobs: &mpsc::Sender<Sent>,
    stop: &AtomicBool,
) -> Result<()> {
    // A controller that stops reading must not hold the plant's shutdown: writes time out.
    stream
        .set_nonblocking(false)
        .and_then(|_| stream.set_read_timeout(Some(Duration::from_millis(100))))
        .and_then(|_| stream.set_write_timeout(Some(Duration::from_secs(5))))
        .and_then(|_| stream.set_nodelay(true))
        .map_err(|e| net("socket", e))?;
    let mut out = std::io::BufWriter::new(stream.try_clone().map_err(|e| net("clone", e))?);
    let mut input = BufReader::new(stream);
    let mut line = String::new();
    loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        match input.read_line(&mut line) {
            Ok(0) => return Ok(()),
            Ok(_) if !line.ends_with('\n') => continue, // the rest of the line is on its way
            Ok(_) => {}
            Err(e) if super::link::nothing_yet(&e) => continue,
            Err(e) => return Err(net("receive", e)),
        }
        let text = std::mem::take(&mut line);
        let req = match serde_json::from_str::<Request>(text.trim()) {
            Ok(r) => r,
            Err(e) => {
                let r = Reply {
                    error: Some(format!("malformed request {:?}: {e}", text.trim())),
                    ..Default::default()
                };
                reply(&mut out, &r)?;
                continue;
            }
        };
        let wanted: Vec<usize> = match &req {
            Request::Info => {
                reply(&mut out, info)?;
                continue;
            }
            Request::Capture { cameras } if cameras.is_empty() => (0..cams.len()).collect(),
            Request::Capture { cameras } => cameras.clone(),
            _ => vec![],
        };
        let capture = matches!(req, Request::Capture { .. });
        if let Some(c) = wanted.iter().find(|c| **c >= cams.len()) {
            let r = Reply {
                error: Some(format!("camera {c}: the cell has {}", cams.len())),
                ..Default::default()
            };
            reply(&mut out, &r)?;
            continue;
        }
        let (tx, rx) = mpsc::channel();
        if jobs.send((req, tx)).is_err() {
            return Ok(()); // the plant's loop ended
        }
        let done = loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(d) => break d,
                Err(mpsc::RecvTimeoutError::Timeout) if !stop.load(Ordering::Relaxed) => {}
                Err(_) => return Ok(()),
            }
        };
        reply(&mut out, &done.reply)?;
        if !capture || done.reply.error.is_some() {
            continue;
        }
        let items = done.items.unwrap_or_default();
        let tick = done.reply.tick;
        let images: Vec<(usize, RgbdImage)> = wanted
            .iter()
            .map(|&c| (c, camera_frame(&cams[c], c, &items, cfg, tick)))
            .collect();
        let header = Frames {
            tick: done.reply.tick,
            frames: images
                .iter()
                .map(|(c, img)| FrameHeader {
                    camera: *c,
                    width: img.width,
                    height: img.height,
                })
                .collect(),
            error: None,
        };
        send_line(&mut out, &header)?;
        for (_, img) in &images {
            let rgb: Vec<u8> = img.rgb.iter().flatten().copied().collect();
            out.write_all(&rgb).map_err(|e| net("send", e))?;
            let depth: Vec<u8> = img.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
            out.write_all(&depth).map_err(|e| net("send", e))?;
        }
        out.flush().map_err(|e| net("send", e))?;
    }
}

/// The controller's end of the channel: a [`Cell`] whose camera and operator are the plant
/// process's.
pub struct LinkCell {
    input: BufReader<TcpStream>,
    out: TcpStream,
    /// What the plant said of itself.
    pub info: Info,
    /// The camera the scripted run looks through.
    camera: usize,
}

impl LinkCell {
    /// Connects to the cell channel at `addr` and asks how the plant runs.
    pub fn connect(addr: SocketAddr, timeout: Duration, camera: usize) -> Result<Self> {
        let stream =
            TcpStream::connect_timeout(&addr, timeout).map_err(|e| net(&format!("{addr}"), e))?;
        stream
            .set_read_timeout(Some(Duration::from_secs(30)))
            .and_then(|_| stream.set_nodelay(true))
            .map_err(|e| net("socket", e))?;
        let out = stream.try_clone().map_err(|e| net("clone", e))?;
        let mut cell = Self {
            input: BufReader::new(stream),
            out,
            info: Info {
                lockstep: false,
                dt_s: 0.0,
                seed: 0,
                depth_unit_m: 0.0,
                cameras: vec![],
            },
            camera,
        };
        cell.send(&Request::Info)?;
        cell.info = cell.read_json("info")?;
        if camera >= cell.info.cameras.len() {
            return Err(Error::invalid(
                "cell channel",
                format!("camera {camera}: the plant has {}", cell.info.cameras.len()),
            ));
        }
        Ok(cell)
    }

    fn send(&mut self, r: &Request) -> Result<()> {
        send_line(&mut self.out, r)
    }

    fn read_json<T: serde::de::DeserializeOwned>(&mut self, what: &str) -> Result<T> {
        read_json(&mut self.input, what)
    }

    /// One request answered by one [`Reply`] (its error, if any, as an error).
    fn ask(&mut self, r: &Request) -> Result<Reply> {
        self.send(r)?;
        let reply: Reply = self.read_json("reply")?;
        match reply.error {
            Some(e) => Err(Error::invalid("cell channel: the plant", e)),
            None => Ok(reply),
        }
    }

    /// The tick, objects on the table and in the bin.
    pub fn status(&mut self) -> Result<Reply> {
        self.ask(&Request::Status)
    }
}

fn read_json<T: serde::de::DeserializeOwned>(
    input: &mut BufReader<TcpStream>,
    what: &str,
) -> Result<T> {
    let mut line = String::new();
    let n = input.read_line(&mut line).map_err(|e| net(what, e))?;
    if n == 0 {
        return Err(Error::invalid("cell channel", "the plant hung up"));
    }
    serde_json::from_str(line.trim()).map_err(|e| {
        Error::invalid(
            "cell channel",
            format!("unreadable {what} ({e}): {:?}", line.trim()),
        )
    })
}

/// A capture the plant acknowledged; its image follows on the stream.
pub struct PendingFrame {
    input: BufReader<TcpStream>,
    tick: u64,
}

impl Develop for PendingFrame {
    fn develop(mut self) -> Result<RgbdImage> {
        let h: Frames = read_json(&mut self.input, "frames")?;
        if let Some(e) = h.error {
            return Err(Error::invalid("cell channel: the plant", e));
        }
        if h.tick != self.tick || h.frames.len() != 1 {
            return Err(Error::invalid(
                "cell channel",
                format!(
                    "frames of tick {} ({} images) for a capture at tick {}",
                    h.tick,
                    h.frames.len(),
                    self.tick
                ),
            ));
        }
        let f = &h.frames[0];
        let n = f.width * f.height;
        let mut rgb = vec![0u8; 3 * n];
        let mut depth = vec![0u8; 4 * n];
        self.input
            .read_exact(&mut rgb)
            .and_then(|_| self.input.read_exact(&mut depth))
            .map_err(|e| net("frame bytes", e))?;
        let depth: Vec<f32> = depth
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(bad) = depth.iter().find(|d| !d.is_finite() || **d < 0.0) {
            return Err(Error::invalid(
                "cell channel",
                format!("a depth of {bad} in camera {}'s frame", f.camera),
            ));
        }
        Ok(RgbdImage {
            width: f.width,
            height: f.height,
            rgb: rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
            depth,
        })
    }
}

impl<R: Robot> Cell<R> for LinkCell {
    type Frame = PendingFrame;

    fn capture(&mut self, _robot: &R) -> Result<PendingFrame> {
        let reply = self.ask(&Request::Capture {
            cameras: vec![self.camera],
        })?;
        let stream = self
            .input
            .get_ref()
            .try_clone()
            .map_err(|e| net("clone", e))?;
        // The frame's bytes are read from the same stream: hand the buffered reader over and
        // keep a fresh one (nothing else is in flight until the frame is read).
        let input = std::mem::replace(&mut self.input, BufReader::new(stream));
        Ok(PendingFrame {
            input,
            tick: reply.tick,
        })
    }

    fn objects(&mut self, _robot: &mut R) -> Result<usize> {
        Ok(self.status()?.objects)
    }

    fn drop_object(
        &mut self,
        _robot: &mut R,
        scene: u64,
        index: usize,
        objects: usize,
    ) -> Result<()> {
        self.ask(&Request::Drop {
            scene,
            index,
            objects,
        })
        .map(|_| ())
    }

    fn clear(&mut self, _robot: &mut R) -> Result<()> {
        self.ask(&Request::Clear).map(|_| ())
    }

    fn binned(&mut self, _robot: &mut R) -> Result<usize> {
        Ok(self.status()?.binned)
    }
}
