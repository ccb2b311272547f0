//! PNG figures of a Monte Carlo (`ccoguide montecarlo`): the collision rate per mode with its
//! 95 % Wilson interval beside the paper's Table 2, the distribution of each run's minimum
//! clearance per mode, and the goal-reach rate per mode; for a suite, the collision rate and
//! the goal-reach rate per scenario and mode (one colour per mode, [`mode_colour`]). Modes and
//! scenarios stand in the order the user gave; a mode whose runs all failed has no bar.

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::montecarlo::{ModeStats, MonteCarlo, PAPER_TABLE_2};
use super::plots::{draw_err, ensure_font};
use super::suite::Suite;
use crate::error::SimError;

const OURS: RGBColor = RGBColor(0, 90, 200);
const PAPER: RGBColor = RGBColor(220, 60, 30);

/// The colour of a guidance mode in the suite's figures (by name, so that a mode keeps its
/// colour whatever the order).
#[must_use]
pub fn mode_colour(mode: &str) -> RGBColor {
    match mode {
        "robust" => OURS,
        "robust-no-thrust" => RGBColor(230, 150, 0),
        "original-cco" => RGBColor(120, 120, 120),
        _ => RGBColor(40, 160, 90),
    }
}

/// The mode name at axis position `x` (modes sit at 0, 1, …; nothing between them).
fn mode_label<S: AsRef<str>>(names: &[S], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
        names[i as usize].as_ref().to_owned()
    } else {
        String::new()
    }
}

/// One bar: mode, value and interval (None: every run failed), the paper's value.
struct Bar {
    name: String,
    value: Option<f64>,
    ci: Option<[f64; 2]>,
    paper: Option<f64>,
}

/// The error bar of an interval at `x` with whiskers of half-width `w`.
fn whisker(x: f64, ci: [f64; 2], w: f64) -> Vec<PathElement<(f64, f64)>> {
    let style = ShapeStyle::from(&BLACK).stroke_width(2);
    vec![
        PathElement::new(vec![(x, ci[0]), (x, ci[1])], style),
        PathElement::new(vec![(x - w, ci[0]), (x + w, ci[0])], style),
        PathElement::new(vec![(x - w, ci[1]), (x + w, ci[1])], style),
    ]
}

/// A chart of a rate in [0, 1] over `labels` at x = 0, 1, … (caption and axes drawn).
type RateChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn rate_chart<'a, 'b, S: AsRef<str>>(
    root: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    title: &str,
    y_desc: &str,
    labels: &[S],
) -> Result<RateChart<'a, 'b>, String> {
    let n = labels.len() as f64;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n - 0.5), 0.0..1.0)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(labels.len())
        .x_label_formatter(&|x: &f64| mode_label(labels, *x))
        .y_desc(y_desc)
        .y_label_formatter(&|y: &f64| format!("{:.0} %", 100.0 * y))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// The legend of `chart`, upper right.
fn draw_legend<'a, 'b: 'a>(chart: &mut RateChart<'a, 'b>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

fn bars(path: &Path, title: &str, y_desc: &str, bars: &[Bar]) -> Result<(), SimError> {
    let err = draw_err(path);
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let names: Vec<String> = bars.iter().map(|b| b.name.clone()).collect();
    let mut chart = rate_chart(&root, title, y_desc, &names).map_err(&err)?;
    let w = 0.18;
    let with_paper = bars.iter().any(|b| b.paper.is_some());
    let shift = if with_paper { w } else { 0.0 };
    chart
        .draw_series(bars.iter().enumerate().filter_map(|(i, b)| {
            let x = i as f64 - shift;
            b.value
                .map(|v| Rectangle::new([(x - w, 0.0), (x + w, v)], OURS.filled()))
        }))
        .map_err(|e| err(e.to_string()))?
        .label("this project (95 % Wilson interval)")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], OURS.filled()));
    chart
        .draw_series(bars.iter().enumerate().flat_map(|(i, b)| {
            let x = i as f64 - shift;
            b.ci.map_or_else(Vec::new, |ci| whisker(x, ci, w / 2.0))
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
    draw_legend(&mut chart).map_err(&err)?;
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
            paper: PAPER_TABLE_2.iter().find(|p| p.0 == *name).map(|p| p.1),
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

/// One rate of a mode with its interval.
type Rate = fn(&ModeStats) -> (Option<f64>, Option<[f64; 2]>);

/// A rate per scenario (groups along x, in order) and mode (one bar and colour each, in
/// order), with the 95 % Wilson intervals.
fn grouped_bars(
    path: &Path,
    title: &str,
    y_desc: &str,
    suite: &Suite,
    rate: Rate,
) -> Result<(), SimError> {
    let err = draw_err(path);
    let t = &suite.table;
    let names: Vec<&String> = t.scenarios.keys().collect();
    let modes = &t.mode_order;
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = rate_chart(&root, title, y_desc, &names).map_err(&err)?;
    let w = 0.8 / modes.len() as f64;
    for (j, mode) in modes.iter().enumerate() {
        let colour = mode_colour(mode);
        let x_of = |i: usize| i as f64 - 0.4 + w * (j as f64 + 0.5);
        let cells: Vec<(f64, Option<f64>, Option<[f64; 2]>)> = names
            .iter()
            .enumerate()
            .filter_map(|(i, name)| {
                let m = t.scenarios[name.as_str()].modes.get(mode)?;
                let (v, ci) = rate(m);
                Some((x_of(i), v, ci))
            })
            .collect();
        chart
            .draw_series(cells.iter().filter_map(|&(x, v, _)| {
                v.map(|v| {
                    Rectangle::new(
                        [(x - w * 0.45, 0.0), (x + w * 0.45, v.max(0.004))],
                        colour.filled(),
                    )
                })
            }))
            .map_err(|e| err(e.to_string()))?
            .label(mode.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], colour.filled()));
        chart
            .draw_series(
                cells
                    .iter()
                    .flat_map(|&(x, _, ci)| ci.map_or_else(Vec::new, |ci| whisker(x, ci, w * 0.2))),
            )
            .map_err(|e| err(e.to_string()))?;
    }
    draw_legend(&mut chart).map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))
}

/// Draws the suite's `collision_rate.png` and `goal_reached.png` into `dir`.
pub fn draw_suite(dir: &Path, suite: &Suite) -> Result<Vec<PathBuf>, SimError> {
    ensure_font();
    let t = &suite.table;
    let sub = format!(
        "{} runs per scenario and mode, samples {}",
        t.runs, t.samples.preset
    );
    let mut files = Vec::new();
    let p = dir.join("collision_rate.png");
    grouped_bars(
        &p,
        &format!("Collision rate per scenario — {sub}"),
        "runs with a collision (95 % Wilson interval)",
        suite,
        |m| (m.collision_rate, m.collision_rate_ci95),
    )?;
    files.push(p);
    let p = dir.join("goal_reached.png");
    grouped_bars(
        &p,
        &format!(
            "Goal reached (< {} m at the end) — {sub}",
            super::closed_loop::GOAL_RADIUS
        ),
        "runs that reached the goal (95 % Wilson interval)",
        suite,
        |m| (m.goal_reached_rate, m.goal_reached_rate_ci95),
    )?;
    files.push(p);
    Ok(files)
}
