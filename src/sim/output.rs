//! Writes a run's outputs: `summary.json`, `timeseries.csv`, the PNG plots (with the sample
//! cloud of the closest approach when the run recorded one); `run.mcap` is written by the run.

use std::fs;
use std::path::{Path, PathBuf};

use super::closed_loop::RunOutput;
use super::plots;
use super::record::Row;
use crate::error::SimError;

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Writes `summary.json`, `timeseries.csv` and the figures into `dir` (created if missing);
/// returns the files written.
pub fn write_run(dir: &Path, run: &RunOutput) -> Result<Vec<PathBuf>, SimError> {
    fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut written = Vec::new();

    let summary_path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&run.summary).expect("a summary serializes");
    fs::write(&summary_path, json + "\n").map_err(io_err(&summary_path))?;
    written.push(summary_path);

    let csv_path = dir.join("timeseries.csv");
    let every = run.record_every.max(1);
    let thinned: Vec<Row> = run.series.iter().step_by(every).cloned().collect();
    write_csv(&csv_path, &thinned)?;
    written.push(csv_path);

    written.extend(plots::draw_all(dir, run)?);
    if let Some(c) = &run.closest_cloud {
        written.push(super::cloud_plot::draw(dir, c)?);
    }
    if let Some(Ok(r)) = &run.recorded {
        written.push(r.path.clone());
    }
    Ok(written)
}

/// Writes the time series as CSV with the header of [`Row::header`].
pub fn write_csv(path: &Path, rows: &[Row]) -> Result<(), SimError> {
    let to_err = |e: csv::Error| SimError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    };
    let mut w = csv::Writer::from_path(path).map_err(to_err)?;
    let rotors = rows.first().map_or(0, |r| r.rotor.len());
    let obstacles = rows.first().map_or(0, |r| r.clearance.len());
    w.write_record(Row::header(rotors, obstacles))
        .map_err(to_err)?;
    for row in rows {
        // Display of f64 is the shortest representation that reads back exactly.
        w.write_record(row.values().iter().map(f64::to_string))
            .map_err(to_err)?;
    }
    w.flush().map_err(io_err(path))?;
    Ok(())
}
