//! `samples_t<T>.png`: the velocity sample cloud of one tick (the tick of closest approach) in
//! velocity space, from above (v_x–v_y) and from the side (v_x–v_z), each sample coloured by
//! its class ([`CloudClass`]: the same colours as the Foxglove cloud), with v_pref and the
//! chosen target marked. The picture of a tick's choice without Foxglove.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::closed_loop::ClosestCloud;
use crate::error::SimError;
use crate::viz::CloudClass;

fn rgb(c: [f64; 4]) -> RGBColor {
    let b = |x: f64| (x * 255.0).round() as u8;
    // The cloud's translucent classes are drawn opaque but lighter on white paper.
    let mix = |x: f64| b(1.0 - c[3] * (1.0 - x));
    RGBColor(mix(c[0]), mix(c[1]), mix(c[2]))
}

/// Writes the figure of `c` into `dir`; its path (`samples_t<T>.png`, T in s with 2 decimals).
pub fn draw(dir: &Path, c: &ClosestCloud) -> Result<PathBuf, SimError> {
    super::plots::ensure_font();
    let path = dir.join(format!("samples_t{:.2}.png", c.t));
    draw_at(&path, c)?;
    Ok(path)
}

fn draw_at(path: &Path, c: &ClosestCloud) -> Result<(), SimError> {
    let err = |reason: String| SimError::Plot {
        path: path.display().to_string(),
        reason,
    };
    let counts = c.cloud.counts();
    let root = BitMapBackend::new(path, (1400, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let title = format!(
        "Velocity samples at t = {:.2} s (closest approach, clearance {:.2} m): {} inside the CCO, {} outside without a feasible heading, {} feasible",
        c.t,
        c.clearance_m,
        counts[0],
        counts[1],
        counts[2] + counts[3]
    );
    let root = root
        .titled(&title, ("sans-serif", 19))
        .map_err(|e| err(e.to_string()))?;
    let r = c
        .cloud
        .velocities_r
        .iter()
        .map(|v| v.amax())
        .fold(1.0_f64, f64::max)
        * 1.05;
    for (area, (ax, label)) in root
        .split_evenly((1, 2))
        .iter()
        .zip([(1usize, "v_y [m/s]"), (2usize, "v_z [m/s]")])
    {
        let mut chart = ChartBuilder::on(area)
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(60)
            .build_cartesian_2d(-r..r, -r..r)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("v_x [m/s]")
            .y_desc(label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        // Drawn class by class, the candidates on top.
        for class in CloudClass::ALL {
            let color = rgb(class.color());
            let pts: Vec<(f64, f64)> = c
                .cloud
                .velocities_r
                .iter()
                .zip(&c.cloud.classes)
                .filter(|(_, k)| **k == class)
                .map(|(v, _)| (v.x, v[ax]))
                .collect();
            let size = if class == CloudClass::Chosen { 7 } else { 2 };
            chart
                .draw_series(
                    pts.iter()
                        .map(|&p| Circle::new(p, size, ShapeStyle::from(&color).filled())),
                )
                .map_err(|e| err(e.to_string()))?
                .label(format!("{} ({})", class.name(), counts[class as usize]))
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
        }
        let vp = &c.preferred_velocity_r;
        chart
            .draw_series(std::iter::once(Cross::new(
                (vp.x, vp[ax]),
                9,
                ShapeStyle::from(&BLACK).stroke_width(3),
            )))
            .map_err(|e| err(e.to_string()))?
            .label("v_pref")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
        let vt = &c.target_velocity_r;
        chart
            .draw_series(std::iter::once(Circle::new(
                (vt.x, vt[ax]),
                10,
                ShapeStyle::from(&BLACK).stroke_width(2),
            )))
            .map_err(|e| err(e.to_string()))?
            .label("target v*")
            .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))
}
