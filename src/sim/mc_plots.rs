//! PNG figures of a Monte Carlo (`ccoguide montecarlo`): the collision rate per mode with its
//! 95 % Wilson interval beside the paper's Table 2, the distribution of each run's minimum
//! clearance per mode, and the goal-reach rate per mode.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::montecarlo::{MonteCarlo, PAPER_TABLE_2};
use super::plots::{draw_err, ensure_font};
use crate::error::SimError;

const OURS: RGBColor = RGBColor(0, 90, 200);
const PAPER: RGBColor = RGBColor(220, 60, 30);

/// The mode name at axis position `x` (modes sit at 0, 1, …; nothing between them).
fn mode_label<S: AsRef<str>>(names: &[S], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
        names[i as usize].as_ref().to_owned()
    } else {
        String::new()
    }
}

/// One bar: mode, value, interval, the paper's value.
struct Bar {
    name: String,
    value: f64,
    ci: [f64; 2],
    paper: Option<f64>,
}

fn bars(path: &Path, title: &str, y_desc: &str, bars: &[Bar]) -> Result<(), SimError> {
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let n = bars.len() as f64;
    let names: Vec<String> = bars.iter().map(|b| b.name.clone()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n - 0.5), 0.0..1.0)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(bars.len())
        .x_label_formatter(&|x: &f64| mode_label(&names, *x))
        .y_desc(y_desc)
        .y_label_formatter(&|y: &f64| format!("{:.0} %", 100.0 * y))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let w = 0.18;
    let with_paper = bars.iter().any(|b| b.paper.is_some());
    let shift = if with_paper { w } else { 0.0 };
    chart
        .draw_series(bars.iter().enumerate().map(|(i, b)| {
            let x = i as f64 - shift;
            Rectangle::new([(x - w, 0.0), (x + w, b.value)], OURS.filled())
        }))
        .map_err(|e| err(e.to_string()))?
        .label("this project (95 % Wilson interval)")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], OURS.filled()));
    chart
        .draw_series(bars.iter().enumerate().map(|(i, b)| {
            let x = i as f64 - shift;
            PathElement::new(
                vec![(x, b.ci[0]), (x, b.ci[1])],
                ShapeStyle::from(&BLACK).stroke_width(2),
            )
        }))
        .map_err(|e| err(e.to_string()))?;
    chart
        .draw_series(bars.iter().enumerate().flat_map(|(i, b)| {
            let x = i as f64 - shift;
            b.ci.map(|y| {
                PathElement::new(
                    vec![(x - w / 2.0, y), (x + w / 2.0, y)],
                    ShapeStyle::from(&BLACK).stroke_width(2),
                )
            })
        }))
        .map_err(|e| err(e.to_string()))?;
    if with_paper {
        chart
            .draw_series(bars.iter().enumerate().filter_map(|(i, b)| {
                let x = i as f64 + w;
                b.paper
                    .map(|p| Rectangle::new([(x - w, 0.0), (x + w, p.max(0.004))], PAPER.filled()))
            }))
            .map_err(|e| err(e.to_string()))?
            .label("paper, Table 2 (its own scenario)")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], PAPER.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}

/// Each run's minimum clearance per mode (a strip per mode, runs spread sideways by seed);
/// below the dashed zero line is a collision.
fn clearances(path: &Path, mc: &MonteCarlo) -> Result<(), SimError> {
    let err = draw_err(path);
    let modes: Vec<&String> = mc.table.modes.keys().collect();
    let points: Vec<(f64, f64)> = mc
        .runs
        .iter()
        .filter(|r| r.failed.is_empty())
        .filter_map(|r| {
            let i = modes.iter().position(|m| **m == r.mode)?;
            // Deterministic spread in [−0.3, 0.3] from the seed.
            let jitter = ((r.seed.wrapping_mul(0x9E37_79B9) % 1000) as f64 / 1000.0 - 0.5) * 0.6;
            r.min_clearance_m.map(|c| (i as f64 + jitter, c))
        })
        .collect();
    let (lo, hi) = points
        .iter()
        .fold((0.0_f64, 1.0_f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let n = modes.len() as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Minimum clearance of each run ({} runs per mode)",
                mc.table.runs
            ),
            ("sans-serif", 22),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n - 0.5), (lo - 0.2)..(hi + 0.2))
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(modes.len())
        .x_label_formatter(&|x: &f64| mode_label(&modes, *x))
        .y_desc("min clearance ‖r − r_i‖ − ρ_b − ρ_i [m]")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    chart
        .draw_series(DashedLineSeries::new(
            [(-0.5, 0.0), (n - 0.5, 0.0)],
            8,
            5,
            ShapeStyle::from(&PAPER).stroke_width(2),
        ))
        .map_err(|e| err(e.to_string()))?;
    chart
        .draw_series(
            points
                .iter()
                .map(|&(x, y)| Circle::new((x, y), 3, OURS.mix(0.7).filled())),
        )
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}

/// Draws `collision_rate.png`, `min_clearance.png` and `goal_reached.png` into `dir`.
pub fn draw_all(dir: &Path, mc: &MonteCarlo) -> Result<Vec<PathBuf>, SimError> {
    ensure_font();
    let t = &mc.table;
    let cr: Vec<Bar> = t
        .modes
        .iter()
        .map(|(name, m)| Bar {
            name: name.clone(),
            value: m.collision_rate,
            ci: m.collision_rate_ci95,
            paper: PAPER_TABLE_2.iter().find(|p| p.0 == name).map(|p| p.1),
        })
        .collect();
    let goal: Vec<Bar> = t
        .modes
        .iter()
        .map(|(name, m)| Bar {
            name: name.clone(),
            value: m.goal_reached_rate,
            ci: m.goal_reached_rate_ci95,
            paper: None,
        })
        .collect();
    let sub = format!(
        "{} runs per mode, samples {}, τ = {} s",
        t.runs, t.samples.preset, t.horizon_s
    );
    let mut files = Vec::new();
    let p = dir.join("collision_rate.png");
    bars(
        &p,
        &format!("Collision rate — {sub}"),
        "runs with a collision",
        &cr,
    )?;
    files.push(p);
    let p = dir.join("min_clearance.png");
    clearances(&p, mc)?;
    files.push(p);
    let p = dir.join("goal_reached.png");
    bars(
        &p,
        &format!(
            "Goal reached (< {} m at the end) — {sub}",
            super::closed_loop::GOAL_RADIUS
        ),
        "runs that reached the goal",
        &goal,
    )?;
    files.push(p);
    Ok(files)
}
