//! PNG figures of a run in the manner of the paper's Figures 6–8, plus the trajectory, the
//! tracking errors and the disturbance estimate. Text uses the DejaVu Sans font embedded from
//! `assets/`.
//!
//! Two rules hold in every figure: a line that leaves a chart's range is cut where it leaves
//! ([`clip_polyline`]) and resumes where it comes back, never drawn along the frame; and
//! obstacle i has one colour, [`obstacle_color`]`(i)`, in every figure that shows it.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::CoordTranslate;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use super::closed_loop::RunOutput;
use super::record::Row;
use crate::error::SimError;
use crate::viz::palette;

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// Points kept per series after min/max decimation (keeps the envelope of switching signals).
const MAX_POINTS: usize = 3000;
/// Series `i` of a figure (components x, y, z; rotors 1, 2, …): [`palette::series`].
fn series_color(i: usize) -> RGBColor {
    let [r, g, b] = palette::series(i);
    RGBColor(r, g, b)
}

/// The colour of obstacle `index` (0-based, the order of the scenario's obstacles and of the
/// `clearance_*` columns) in every figure: the trajectory, Fig. 6a, and the Foxglove scene
/// ([`palette::obstacle`]). Nine distinct colours, none of them black (the vehicle) or grey (the
/// mesh); past nine they repeat (obstacle 10 has obstacle 1's colour).
#[must_use]
pub fn obstacle_color(index: usize) -> RGBColor {
    let [r, g, b] = palette::obstacle(index);
    RGBColor(r, g, b)
}

/// A chart of a figure as it lies in the PNG: the plotting area's edges in pixels (inclusive:
/// the frame is the pixels on them) and the data range it shows.
#[derive(Debug, Clone, PartialEq)]
pub struct ChartFrame {
    /// Left and right pixel columns of the plotting area.
    pub x_px: (i32, i32),
    /// Top and bottom pixel rows of the plotting area.
    pub y_px: (i32, i32),
    /// Data range of the horizontal axis (left, right).
    pub x: (f64, f64),
    /// Data range of the vertical axis (bottom, top).
    pub y: (f64, f64),
}

/// A figure written to disk, with where its charts lie in it.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The PNG.
    pub path: PathBuf,
    /// Its charts, top to bottom and left to right.
    pub charts: Vec<ChartFrame>,
}

fn chart_frame<DB: DrawingBackend, CT: CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    x: (f64, f64),
    y: (f64, f64),
) -> ChartFrame {
    let (px, py) = area.get_pixel_range();
    ChartFrame {
        x_px: (px.start, px.end),
        y_px: (py.start, py.end),
        x,
        y,
    }
}

/// `points` clipped to the box \[x.0, x.1\] × \[y.0, y.1\]: the parts of the polyline inside,
/// each a polyline of its own, ending where the path leaves the box and starting where it comes
/// back (Liang–Barsky on each segment). A figure draws each part on its own, so a path that
/// leaves a chart is cut at the frame instead of being drawn along it (plotters clamps points
/// outside the plotting area onto its edge).
#[must_use]
pub fn clip_polyline(points: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: (f64, f64)| p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1;
    if let [p] = points {
        return if inside(*p) {
            vec![vec![*p]]
        } else {
            Vec::new()
        };
    }
    let mut parts = Vec::new();
    let mut part: Vec<(f64, f64)> = Vec::new();
    for w in points.windows(2) {
        match clip_segment(w[0], w[1], x, y) {
            Some((a, b)) => {
                if part.last() != Some(&a) && !part.is_empty() {
                    parts.push(std::mem::take(&mut part));
                }
                if part.is_empty() {
                    part.push(a);
                }
                part.push(b);
                if b != w[1] {
                    parts.push(std::mem::take(&mut part));
                }
            }
            None if !part.is_empty() => parts.push(std::mem::take(&mut part)),
            None => {}
        }
    }
    if !part.is_empty() {
        parts.push(part);
    }
    parts
}

/// The part of the segment p→q inside the box (Liang–Barsky), its ends exactly p and q where
/// they lie inside; None when the segment misses the box (or holds a NaN).
fn clip_segment(
    p: (f64, f64),
    q: (f64, f64),
    x: (f64, f64),
    y: (f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    // Each side as `den · t ≤ num` for the point p + t (q − p).
    for (den, num) in [
        (-dx, p.0 - x.0),
        (dx, x.1 - p.0),
        (-dy, p.1 - y.0),
        (dy, y.1 - p.1),
    ] {
        if den == 0.0 {
            if num < 0.0 || num.is_nan() {
                return None;
            }
        } else {
            let t = num / den;
            if t.is_nan() {
                return None;
            }
            if den < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            p
        } else if t == 1.0 {
            q
        } else {
            (p.0 + t * dx, p.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

/// Pixels a clipped line keeps from the frame (a 2-px stroke reaches one pixel beside its
/// centre line; anti-aliasing one more).
const FRAME_GAP_PX: f64 = 3.0;

/// The data box of `frame` shrunk by [`FRAME_GAP_PX`] on every side: lines clipped to it end
/// just inside the frame.
fn inner_box(frame: &ChartFrame) -> ((f64, f64), (f64, f64)) {
    let gap = |(a, b): (f64, f64), (p0, p1): (i32, i32)| {
        let per_px = (b - a) / f64::from((p1 - p0).max(1));
        (a + FRAME_GAP_PX * per_px, b - FRAME_GAP_PX * per_px)
    };
    (gap(frame.x, frame.x_px), gap(frame.y, frame.y_px))
}

/// One line of a panel.
struct Line {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

/// One chart of a figure.
struct Panel {
    y_label: String,
    lines: Vec<Line>,
    /// Upper end of the y axis, when the interesting part is near the bottom: lines are cut
    /// above it (the figure's title should say so, see [`cut_note`]).
    y_cap: Option<f64>,
}

pub(super) fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let parsed = register_font("sans-serif", FontStyle::Normal, FONT).is_ok();
        assert!(parsed, "the embedded DejaVu Sans font parses");
    });
}

/// Min/max decimation to at most `MAX_POINTS` points, in time order.
fn decimate(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let bucket = points.len().div_ceil(MAX_POINTS / 2);
    points
        .chunks(bucket)
        .flat_map(|c| {
            let lo = c
                .iter()
                .copied()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            let hi = c
                .iter()
                .copied()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            if lo.0 <= hi.0 { [lo, hi] } else { [hi, lo] }
        })
        .collect()
}

fn series(rows: &[Row], f: impl Fn(&Row) -> f64) -> Vec<(f64, f64)> {
    decimate(rows.iter().map(|r| (r.t, f(r))).collect())
}

fn line(label: impl Into<String>, color: RGBColor, dashed: bool, points: Vec<(f64, f64)>) -> Line {
    Line {
        label: label.into(),
        color,
        dashed,
        points,
    }
}

pub(super) fn draw_err(path: &Path) -> impl Fn(String) -> SimError {
    let path = path.display().to_string();
    move |reason| SimError::Plot {
        path: path.clone(),
        reason,
    }
}

/// Draws a figure of stacked panels sharing the time axis.
fn figure_with_frames(
    dir: &Path,
    file: &str,
    title: &str,
    panels: &[Panel],
) -> Result<Figure, SimError> {
    ensure_font();
    let path = dir.join(file);
    let charts = draw_figure(&path, title, panels)?;
    Ok(Figure { path, charts })
}

/// [`figure_with_frames`], for its file.
fn figure(dir: &Path, file: &str, title: &str, panels: &[Panel]) -> Result<PathBuf, SimError> {
    figure_with_frames(dir, file, title, panels).map(|f| f.path)
}

/// ", cut above 25 m" when some line of `panel` rises above its cap (for the title).
fn cut_note(panel: &Panel, unit: &str) -> String {
    match panel.y_cap {
        Some(cap)
            if panel
                .lines
                .iter()
                .any(|l| l.points.iter().any(|p| p.1 > cap)) =>
        {
            format!("; lines cut above {cap} {unit}")
        }
        _ => String::new(),
    }
}

fn draw_figure(path: &Path, title: &str, panels: &[Panel]) -> Result<Vec<ChartFrame>, SimError> {
    let err = draw_err(path);
    let height = (260 * panels.len() as u32 + 60).max(460);
    let root = BitMapBackend::new(path, (1100, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = root
        .titled(title, ("sans-serif", 26))
        .map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((panels.len(), 1));
    let mut frames = Vec::new();
    for (area, panel) in areas.iter().zip(panels) {
        let (mut t0, mut t1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for l in &panel.lines {
            for &(t, y) in &l.points {
                t0 = t0.min(t);
                t1 = t1.max(t);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if t0 > t1 {
            continue;
        }
        if let Some(cap) = panel.y_cap {
            y1 = y1.min(cap);
        }
        // The data box: lines are clipped to it, and the axes leave a margin around it, so no
        // line lies on the frame (at the sides: 1 % of the run).
        let t1 = t1.max(t0 + 1e-9);
        let (data_t, data_y) = ((t0, t1), (y0, y1));
        let pad = ((y1 - y0) * 0.08).max(1e-9 * y1.abs().max(1.0)).max(1e-12);
        let t_pad = (t1 - t0) * 0.01;
        let (x_range, y_range) = ((t0 - t_pad, t1 + t_pad), (y0 - pad, y1 + pad));
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(80)
            .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
            .map_err(|e| err(e.to_string()))?;
        frames.push(chart_frame(chart.plotting_area(), x_range, y_range));
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for l in &panel.lines {
            let style = ShapeStyle::from(&l.color).stroke_width(if l.dashed { 2 } else { 1 });
            let color = l.color;
            let mut parts = clip_polyline(&l.points, data_t, data_y);
            if parts.is_empty() {
                parts.push(Vec::new()); // keeps the legend entry
            }
            for (k, part) in parts.iter().enumerate() {
                let anno = if l.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(part.iter().copied(), 8, 5, style))
                        .map_err(|e| err(e.to_string()))?
                } else {
                    chart
                        .draw_series(LineSeries::new(part.iter().copied(), style))
                        .map_err(|e| err(e.to_string()))?
                };
                if k == 0 {
                    anno.label(l.label.as_str()).legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 22, y)],
                            ShapeStyle::from(&color).stroke_width(2),
                        )
                    });
                }
            }
        }
        // Legend in the right-hand corner the data leaves free at the end of the run.
        let tail: Vec<f64> = panel
            .lines
            .iter()
            .flat_map(|l| l.points.iter())
            .filter(|(t, _)| *t >= t1 - 0.2 * (t1 - t0))
            .map(|(_, y)| *y)
            .collect();
        let upper_busy = tail.iter().any(|y| *y > y0 + 0.6 * (y1 - y0));
        let lower_busy = tail.iter().any(|y| *y < y0 + 0.4 * (y1 - y0));
        chart
            .configure_series_labels()
            .position(if upper_busy && !lower_busy {
                SeriesLabelPosition::LowerRight
            } else {
                SeriesLabelPosition::UpperRight
            })
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(frames)
}

fn constant(rows: &[Row], value: f64) -> Vec<(f64, f64)> {
    match (rows.first(), rows.last()) {
        (Some(a), Some(b)) => vec![(a.t, value), (b.t, value)],
        _ => Vec::new(),
    }
}

/// A vector signal read from a row, with the legend suffix of its dashed line.
type Overlay<'a> = (&'a str, &'a dyn Fn(&Row) -> [f64; 3]);

/// Three panels, one per component, of a measured vector (solid) and its command (dashed).
fn components(
    rows: &[Row],
    names: [&str; 3],
    unit: &str,
    scale: f64,
    measured: impl Fn(&Row) -> [f64; 3],
    command: Option<Overlay<'_>>,
) -> Vec<Panel> {
    (0..3)
        .map(|i| {
            let mut lines = vec![line(
                names[i],
                series_color(i),
                false,
                series(rows, |r| measured(r)[i] * scale),
            )];
            if let Some((suffix, cmd)) = command {
                lines.push(line(
                    format!("{} {suffix}", names[i]),
                    BLACK,
                    true,
                    series(rows, |r| cmd(r)[i] * scale),
                ));
            }
            Panel {
                y_label: format!("{} [{unit}]", names[i]),
                lines,
                y_cap: None,
            }
        })
        .collect()
}

fn v3(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// "paper-mc (seed 0, mode robust)": the run, for titles.
fn tag(run: &RunOutput) -> String {
    let s = &run.summary;
    format!("{} (seed {}, mode {})", s.scenario, s.seed, s.mode)
}

/// The distance cap of Fig. 6a \[m\]: the part that matters is near ρ_b + ρ_i.
const DISTANCE_CAP_M: f64 = 25.0;

/// `fig6a_obstacle_distance.png` (Fig. 6a): the distance to each obstacle, in its
/// [`obstacle_color`], against ρ_b + ρ_i; lines are cut above [`DISTANCE_CAP_M`] (the title
/// says so when one is). None for a run without obstacles.
pub fn obstacle_distance(dir: &Path, run: &RunOutput) -> Result<Option<Figure>, SimError> {
    let rows = &run.series;
    if run.collision_distance.is_empty() || rows.is_empty() {
        return Ok(None);
    }
    let mut lines: Vec<Line> = run
        .collision_distance
        .iter()
        .enumerate()
        .map(|(i, d)| {
            line(
                format!("obstacle {}", i + 1),
                obstacle_color(i),
                false,
                series(rows, |r| r.clearance[i] + d),
            )
        })
        .collect();
    lines.push(line(
        "ρ_b + ρ_i",
        BLACK,
        true,
        constant(rows, run.collision_distance[0]),
    ));
    let panel = Panel {
        y_label: "|r − r_i| [m]".into(),
        lines,
        y_cap: Some(DISTANCE_CAP_M),
    };
    let title = format!(
        "Fig. 6a: distance to the obstacles, {}{}",
        tag(run),
        cut_note(&panel, "m")
    );
    figure_with_frames(dir, "fig6a_obstacle_distance.png", &title, &[panel]).map(Some)
}

/// Draws every figure into `dir`; returns the files.
pub fn draw_all(dir: &Path, run: &RunOutput) -> Result<Vec<PathBuf>, SimError> {
    let rows = &run.series;
    if rows.is_empty() {
        return Ok(Vec::new());
    }
    let tag = tag(run);
    let mut out = vec![trajectory(dir, run)?.path];

    if let Some(f) = obstacle_distance(dir, run)? {
        out.push(f.path);
    }

    out.push(figure(
        dir,
        "fig6b_speed.png",
        &format!("Fig. 6b: speed and its bound, {tag}"),
        &[Panel {
            y_label: "|v| [m/s]".into(),
            lines: vec![
                line("|v|", series_color(0), false, series(rows, |r| r.v.norm())),
                line("v_max", BLACK, true, constant(rows, run.v_max)),
            ],
            y_cap: None,
        }],
    )?);

    let n_r = rows[0].rotor.len();
    let mut rotor_lines: Vec<Line> = (0..n_r)
        .map(|i| {
            line(
                format!("f{}", i + 1),
                series_color(i),
                false,
                series(rows, |r| r.rotor[i]),
            )
        })
        .collect();
    let (lo, hi) = &run.rotor_bounds;
    let lo_min = lo.iter().copied().fold(f64::MAX, f64::min);
    let hi_max = hi.iter().copied().fold(f64::MIN, f64::max);
    rotor_lines.push(line("f_min", BLACK, true, constant(rows, lo_min)));
    rotor_lines.push(line("f_max", BLACK, true, constant(rows, hi_max)));
    out.push(figure(
        dir,
        "fig6c_rotor_thrusts.png",
        &format!("Fig. 6c: rotor thrust commands and F, {tag}"),
        &[Panel {
            y_label: "rotor thrust [N]".into(),
            lines: rotor_lines,
            y_cap: None,
        }],
    )?);

    out.push(figure(
        dir,
        "fig7a_position.png",
        &format!("Fig. 7a: position r (solid) and its command (dashed), {tag}"),
        &components(
            rows,
            ["x", "y", "z"],
            "m",
            1.0,
            |r| v3(&r.r),
            Some(("command", &|r: &Row| v3(&r.r_cmd))),
        ),
    )?);
    out.push(figure(
        dir,
        "fig7b_attitude.png",
        &format!("Fig. 7b: attitude (solid) and command (dashed), 1-2-3 Euler angles, {tag}"),
        &components(
            rows,
            ["φ", "θ", "ψ"],
            "deg",
            180.0 / std::f64::consts::PI,
            |r| v3(&r.euler),
            Some(("command", &|r: &Row| v3(&r.euler_cmd))),
        ),
    )?);
    out.push(figure(
        dir,
        "fig7c_force.png",
        &format!("Fig. 7c: control force command f_c, {tag}"),
        &components(
            rows,
            ["f_c,x", "f_c,y", "f_c,z"],
            "N",
            1.0,
            |r| v3(&r.force_cmd),
            None,
        ),
    )?);
    out.push(figure(
        dir,
        "fig7d_torque.png",
        &format!("Fig. 7d: control torque command τ_b (body frame), {tag}"),
        &components(
            rows,
            ["τ_x", "τ_y", "τ_z"],
            "N·m",
            1.0,
            |r| v3(&r.torque_cmd_b),
            None,
        ),
    )?);
    out.push(figure(
        dir,
        "fig8_sliding.png",
        &format!("Fig. 8: norm of the attitude sliding variable s, {tag}"),
        &[Panel {
            y_label: "|s| [1/s]".into(),
            lines: vec![line(
                "|s|",
                series_color(0),
                false,
                series(rows, |r| r.sliding_norm),
            )],
            y_cap: None,
        }],
    )?);
    out.push(figure(
        dir,
        "tracking_errors.png",
        &format!("Tracking errors, {tag}"),
        &[
            Panel {
                y_label: "|r − r_cmd| [m]".into(),
                lines: vec![line(
                    "|r − r_cmd|",
                    series_color(0),
                    false,
                    series(rows, |r| (r.r - r.r_cmd).norm()),
                )],
                y_cap: None,
            },
            Panel {
                y_label: "|v − v_cmd| [m/s]".into(),
                lines: vec![line(
                    "|v − v_cmd|",
                    series_color(1),
                    false,
                    series(rows, |r| (r.v - r.v_cmd).norm()),
                )],
                y_cap: None,
            },
            Panel {
                y_label: "attitude error [mrad]".into(),
                lines: vec![line(
                    "rotation angle of D·D_cmd^T",
                    series_color(2),
                    false,
                    series(rows, |r| r.attitude_error * 1e3),
                )],
                y_cap: None,
            },
        ],
    )?);
    out.push(figure(
        dir,
        "disturbance_estimate.png",
        &format!("Disturbance force f_d (dashed) and its observer estimate (solid), {tag}"),
        &components(
            rows,
            ["f_d,x", "f_d,y", "f_d,z"],
            "N",
            1.0,
            |r| v3(&r.fd_hat),
            Some(("true", &|r: &Row| v3(&r.fd))),
        ),
    )?);
    Ok(out)
}

/// A circle of radius `r` around `c` in data coordinates (the views have equal axes).
fn ring(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 48.0;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// `trajectory.png`: the flight seen from above (x–y) and from the side (x–z), with each
/// obstacle's path in its [`obstacle_color`] and, at its closest approach, the obstacle's and
/// the vehicle's radii (so that a collision shows as overlapping circles). The views have equal
/// axes around the vehicle's path; an obstacle's path is cut where it leaves a view and resumes
/// where it comes back.
pub fn trajectory(dir: &Path, run: &RunOutput) -> Result<Figure, SimError> {
    ensure_font();
    let path = dir.join("trajectory.png");
    let err = draw_err(&path);
    let rows = &run.series;
    let s = &run.summary;
    let root = BitMapBackend::new(&path, (1400, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = root
        .titled(
            &format!(
                "Trajectory, {}: {} collision(s), min clearance {}",
                tag(run),
                s.collisions,
                s.min_clearance_m
                    .map_or("—".into(), |c| format!("{c:.2} m"))
            ),
            ("sans-serif", 22),
        )
        .map_err(|e| err(e.to_string()))?;
    let views = root.split_evenly((1, 2));
    // The closest approach of each obstacle: its row.
    let closest: Vec<usize> = (0..run.obstacles.len())
        .map(|i| {
            (0..rows.len())
                .min_by(|&a, &b| rows[a].clearance[i].total_cmp(&rows[b].clearance[i]))
                .unwrap_or(0)
        })
        .collect();
    let rho_b = run
        .collision_distance
        .first()
        .zip(run.obstacles.first())
        .map_or(0.5, |(d, o)| d - o.radius);
    let mut charts = Vec::new();
    for (view, (name, ax)) in views
        .iter()
        .zip([("top view", 1usize), ("side view", 2usize)])
    {
        let pick = |v: &nalgebra::Vector3<f64>| (v.x, v[ax]);
        let own: Vec<(f64, f64)> = decimate_path(rows.iter().map(|r| pick(&r.r)).collect());
        let obstacle_paths: Vec<Vec<(f64, f64)>> = run
            .obstacles
            .iter()
            .map(|o| {
                decimate_path(
                    rows.iter()
                        .step_by(20)
                        .map(|r| pick(&o.position(r.t)))
                        .collect(),
                )
            })
            .collect();
        // Equal axes around the vehicle's path, with a margin.
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in &own {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let span = (x1 - x0).max(y1 - y0).max(1.0) * 0.6 + 3.0;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let (x_range, y_range) = ((cx - span, cx + span), (cy - span, cy + span));
        let y_name = if ax == 1 { "y [m]" } else { "z [m]" };
        let mut chart = ChartBuilder::on(view)
            .caption(name, ("sans-serif", 18))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
            .map_err(|e| err(e.to_string()))?;
        let frame = chart_frame(chart.plotting_area(), x_range, y_range);
        let (bx, by) = inner_box(&frame);
        charts.push(frame);
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc(y_name)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for (i, p) in obstacle_paths.iter().enumerate() {
            let color = obstacle_color(i);
            let mut parts = clip_polyline(p, bx, by);
            if parts.is_empty() {
                parts.push(Vec::new()); // keeps the legend entry
            }
            for (k, part) in parts.iter().enumerate() {
                let drawn = chart
                    .draw_series(LineSeries::new(part.iter().copied(), color))
                    .map_err(|e| err(e.to_string()))?;
                if k == 0 {
                    drawn
                        .label(format!("obstacle {}", i + 1))
                        .legend(move |(x, y)| {
                            PathElement::new(
                                vec![(x, y), (x + 22, y)],
                                ShapeStyle::from(&color).stroke_width(2),
                            )
                        });
                }
            }
            let row = &rows[closest[i]];
            let o = &run.obstacles[i];
            for (c, r) in [(pick(&o.position(row.t)), o.radius), (pick(&row.r), rho_b)] {
                chart
                    .draw_series(
                        clip_polyline(&ring(c, r), bx, by).into_iter().map(|arc| {
                            PathElement::new(arc, ShapeStyle::from(&color).stroke_width(2))
                        }),
                    )
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        chart
            .draw_series(LineSeries::new(
                own.iter().copied(),
                ShapeStyle::from(&BLACK).stroke_width(2),
            ))
            .map_err(|e| err(e.to_string()))?
            .label("vehicle (circles: radii at each closest approach)")
            .legend(|(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 22, y)],
                    ShapeStyle::from(&BLACK).stroke_width(2),
                )
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(Figure {
        path: path.clone(),
        charts,
    })
}

/// A path thinned to at most `MAX_POINTS` points (every k-th, the last kept).
fn decimate_path(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let k = points.len().div_ceil(MAX_POINTS);
    let last = *points.last().expect("non-empty");
    let mut out: Vec<(f64, f64)> = points.into_iter().step_by(k).collect();
    out.push(last);
    out
}
