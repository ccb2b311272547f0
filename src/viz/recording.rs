//! A run as an MCAP file for Foxglove: one `foxglove::Context` per run (runs go in parallel, so
//! never the global one), the [`super::scene`] channels on it, LZ4-compressed chunks, log time
//! = simulation time.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use foxglove::{Context, McapCompression, McapWriteOptions, McapWriterHandle};

use super::scene::{SceneChannels, TickFrame};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write the MCAP recording {path}: {reason}")]
pub struct RecordingError {
    /// The file.
    pub path: String,
    /// The cause.
    pub reason: String,
}

/// What a closed recording wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Recorded {
    /// The file.
    pub path: PathBuf,
    /// Its size \[bytes\].
    pub bytes: u64,
    /// Time spent logging and writing it \[s\] (wall clock, the run's own time excluded).
    pub write_s: f64,
}

/// One run's recording.
pub struct RunRecording {
    path: PathBuf,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    scene: SceneChannels,
    // Kept alive as long as the channels log into it.
    _context: Arc<Context>,
    busy_s: f64,
}

impl std::fmt::Debug for RunRecording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunRecording")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl RunRecording {
    /// Creates (or replaces) the file at `path`; its folder must exist and be writable.
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        let err = |reason: String| RecordingError {
            path: path.display().to_string(),
            reason,
        };
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let context = Context::new();
        let options = McapWriteOptions::default().compression(Some(McapCompression::Lz4));
        let writer = context
            .mcap_writer_with_options(options)
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        let scene = SceneChannels::new(&context, "");
        Ok(Self {
            path: path.to_owned(),
            writer: Some(writer),
            scene,
            _context: context,
            busy_s: 0.0,
        })
    }

    /// Checks that a recording can be written at `path` (its folder exists and takes a file),
    /// before a run starts: creates the file and removes it again.
    pub fn check_writable(path: &Path) -> Result<(), RecordingError> {
        File::create(path)
            .and_then(|_| std::fs::remove_file(path))
            .map_err(|e| RecordingError {
                path: path.display().to_string(),
                reason: e.to_string(),
            })
    }

    /// Records one tick.
    pub fn tick(&mut self, frame: &TickFrame<'_>) {
        let started = Instant::now();
        self.scene.tick(frame);
        self.busy_s += started.elapsed().as_secs_f64();
    }

    /// Records an entry into a collision.
    pub fn collision(&mut self, t: f64, obstacle: &str, clearance_m: f64) {
        self.scene.collision(t, obstacle, clearance_m);
    }

    /// Records a line on `/log` at `t` \[s\].
    pub fn note(&mut self, t: f64, message: String) {
        self.scene.note(t, message);
    }

    /// Finishes the file.
    pub fn close(mut self) -> Result<Recorded, RecordingError> {
        let started = Instant::now();
        let err = |reason: String| RecordingError {
            path: self.path.display().to_string(),
            reason,
        };
        if let Some(w) = self.writer.take() {
            let mut out = w.close().map_err(|e| err(e.to_string()))?;
            std::io::Write::flush(&mut out).map_err(|e| err(e.to_string()))?;
        }
        let bytes = std::fs::metadata(&self.path)
            .map_err(|e| err(e.to_string()))?
            .len();
        Ok(Recorded {
            path: self.path.clone(),
            bytes,
            write_s: self.busy_s + started.elapsed().as_secs_f64(),
        })
    }
}
