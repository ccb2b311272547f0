//! The figures of a run (`sim::plots`): lines are cut at a chart's frame, never drawn along it,
//! and each obstacle has one colour, `obstacle_color(i)`, in every figure.
//!
//! The images are read back from the PNGs the figures wrote. A pixel "has obstacle i's colour"
//! when it is that colour blended with white at a weight of 0.5 or more, to within 12 levels per
//! channel: the 1-px lines are anti-aliased, but along a line every column (or row) has a pixel
//! of weight ≥ 0.5, and a line drawn along the frame is not anti-aliased at all. The mesh is
//! neutral grey and the vehicle black; no grey passes for an obstacle colour (tested below).

use crate::common;

use ccoguide::sim::closed_loop::{RunOutput, SimConfig, SimMode, run};
use ccoguide::sim::plots::{ChartFrame, Figure, clip_polyline, obstacle_color};
use ccoguide::sim::scenario::ScenarioKind;
use plotters::style::RGBColor;

/// An RGB8 image read back from a PNG.
struct Image {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Image {
    fn read(path: &std::path::Path) -> Self {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .unwrap();
        let mut rgb = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut rgb).unwrap();
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Rgb, png::BitDepth::Eight),
            "{}",
            path.display()
        );
        rgb.truncate(info.buffer_size());
        Self {
            width: info.width,
            height: info.height,
            rgb,
        }
    }

    fn pixel(&self, x: i32, y: i32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Every pixel, with its position.
    fn pixels(&self) -> impl Iterator<Item = ((i32, i32), [u8; 3])> + '_ {
        (0..self.height as i32)
            .flat_map(move |y| (0..self.width as i32).map(move |x| ((x, y), self.pixel(x, y))))
    }
}

/// Whether `p` is `c` blended with white at a weight of at least 0.5 (to 12 levels).
fn has_color(p: [u8; 3], c: RGBColor) -> bool {
    let d = [255.0 - c.0 as f64, 255.0 - c.1 as f64, 255.0 - c.2 as f64];
    let q = [
        255.0 - p[0] as f64,
        255.0 - p[1] as f64,
        255.0 - p[2] as f64,
    ];
    let a = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    (0.5..=1.05).contains(&a) && (0..3).all(|k| (q[k] - a * d[k]).abs() <= 12.0)
}

/// The pixels on `frame`'s edges.
fn frame_pixels(frame: &ChartFrame) -> Vec<(i32, i32)> {
    let (l, r) = frame.x_px;
    let (t, b) = frame.y_px;
    let mut px: Vec<(i32, i32)> = (l..=r).flat_map(|x| [(x, t), (x, b)]).collect();
    px.extend((t..=b).flat_map(|y| [(l, y), (r, y)]));
    px
}

/// The pixels on the frames of `figure` that have the colour of one of `n` obstacles.
fn obstacle_pixels_on_frames(figure: &Figure, n: usize) -> Vec<((i32, i32), [u8; 3], usize)> {
    let img = Image::read(&figure.path);
    figure
        .charts
        .iter()
        .flat_map(frame_pixels)
        .filter_map(|(x, y)| {
            let p = img.pixel(x, y);
            (0..n)
                .find(|&i| has_color(p, obstacle_color(i)))
                .map(|i| ((x, y), p, i))
        })
        .collect()
}

/// paper-mc seed 0, robust, in process: five obstacles, whose paths leave the trajectory's
/// views and whose distances rise past Fig. 6a's cap.
fn paper_mc_seed_0() -> RunOutput {
    run(&SimConfig::new(ScenarioKind::PaperMc, 0, SimMode::Robust)).unwrap()
}

#[test]
fn figures_cut_obstacle_lines_at_the_frame_and_give_each_obstacle_one_colour() {
    // Given a run whose obstacles leave the trajectory's views and rise above Fig. 6a's range,
    // when both figures are drawn, no pixel of an obstacle's colour lies on a chart's frame
    // (before the cut, plotters drew those parts along the frame), and obstacle i is drawn in
    // obstacle_color(i) in both.
    let dir = common::tmp("sim_plots");
    let out = paper_mc_seed_0();
    let n = out.obstacles.len();
    assert_eq!(n, 5);
    let trajectory = ccoguide::sim::plots::trajectory(&dir, &out).unwrap();
    let distance = ccoguide::sim::plots::obstacle_distance(&dir, &out)
        .unwrap()
        .expect("a run with obstacles has Fig. 6a");
    assert_eq!(trajectory.charts.len(), 2);
    assert_eq!(distance.charts.len(), 1);

    // The run is a test of the cut: in each view some obstacle path leaves the range, and some
    // distance rises above Fig. 6a's axis.
    for (chart, ax) in trajectory.charts.iter().zip([1, 2]) {
        let leaves = out.obstacles.iter().any(|o| {
            out.series.iter().any(|r| {
                let p = o.position(r.t);
                !(chart.x.0..=chart.x.1).contains(&p.x) || !(chart.y.0..=chart.y.1).contains(&p[ax])
            })
        });
        assert!(leaves, "no obstacle leaves the view {chart:?}");
    }
    let top = distance.charts[0].y.1;
    assert!(
        out.series.iter().any(|r| r
            .clearance
            .iter()
            .zip(&out.collision_distance)
            .any(|(c, d)| c + d > top)),
        "no distance above Fig. 6a's range ({top} m)"
    );

    for figure in [&trajectory, &distance] {
        let on_frame = obstacle_pixels_on_frames(figure, n);
        assert!(
            on_frame.is_empty(),
            "{}: {} obstacle-coloured pixels on the frame, e.g. {:?}",
            figure.path.display(),
            on_frame.len(),
            &on_frame[..on_frame.len().min(5)]
        );
        // Obstacle i's lines (and legend swatch) are in obstacle_color(i), exactly at the
        // centre of the strokes.
        let img = Image::read(&figure.path);
        for i in 0..n {
            let c = obstacle_color(i);
            let exact = img.pixels().filter(|(_, p)| *p == [c.0, c.1, c.2]).count();
            assert!(
                exact >= 100,
                "{}: obstacle {} ({c:?}) has {exact} pixels of its colour",
                figure.path.display(),
                i + 1
            );
        }
    }
}

#[test]
fn obstacle_colors_are_one_per_index_distinct_and_unlike_the_vehicle_and_the_mesh() {
    // Given the palette, each index has one colour (the same on every call: every figure asks
    // the same function), nine indices have nine distinct saturated colours (neither the
    // vehicle's black nor the mesh's grey), and index i + 9 repeats index i.
    let palette: Vec<RGBColor> = (0..9).map(obstacle_color).collect();
    for (i, c) in palette.iter().enumerate() {
        assert_eq!(obstacle_color(i), *c);
        assert_eq!(obstacle_color(i + 9), *c, "the palette repeats after nine");
        let (hi, lo) = (c.0.max(c.1).max(c.2), c.0.min(c.1).min(c.2));
        assert!(hi - lo >= 60, "obstacle {} is not saturated: {c:?}", i + 1);
        for (j, d) in palette.iter().enumerate().skip(i + 1) {
            let dist = [(c.0, d.0), (c.1, d.1), (c.2, d.2)]
                .iter()
                .map(|(a, b)| (*a as i32 - *b as i32).abs())
                .max()
                .unwrap();
            assert!(dist >= 60, "obstacles {} and {} look alike", i + 1, j + 1);
            // The image test tells them apart too.
            assert!(!has_color([d.0, d.1, d.2], *c), "{} {}", i + 1, j + 1);
        }
        for neutral in [[0, 0, 0], [128, 128, 128], [200, 200, 200], [255, 255, 255]] {
            assert!(
                !has_color(neutral, *c),
                "{neutral:?} passes for obstacle {}",
                i + 1
            );
        }
    }
}

#[test]
fn a_clipped_polyline_breaks_where_it_leaves_the_box_and_resumes_where_it_returns() {
    let bx = ((0.0, 10.0), (0.0, 10.0));
    let clip = |pts: &[(f64, f64)]| clip_polyline(pts, bx.0, bx.1);
    // Inside: unchanged.
    let inside = [(1.0, 1.0), (5.0, 2.0), (9.0, 9.0)];
    assert_eq!(clip(&inside), vec![inside.to_vec()]);
    // Out through the top at x = 5, back in through the top at x = 7: two parts, cut on the
    // edge (no point of either lies above it).
    let out_and_back = [(1.0, 8.0), (5.0, 12.0), (7.0, 12.0), (8.0, 8.0)];
    let parts = clip(&out_and_back);
    assert_eq!(parts.len(), 2, "{parts:?}");
    assert_eq!(parts[0].first(), Some(&(1.0, 8.0)));
    approx::assert_relative_eq!(parts[0].last().unwrap().0, 3.0, epsilon = 1e-12);
    approx::assert_relative_eq!(parts[0].last().unwrap().1, 10.0, epsilon = 1e-12);
    approx::assert_relative_eq!(parts[1][0].0, 7.5, epsilon = 1e-12);
    approx::assert_relative_eq!(parts[1][0].1, 10.0, epsilon = 1e-12);
    assert_eq!(parts[1].last(), Some(&(8.0, 8.0)));
    // A segment from outside to outside across the box: its chord.
    let across = clip(&[(-5.0, 5.0), (15.0, 5.0)]);
    assert_eq!(across, vec![vec![(0.0, 5.0), (10.0, 5.0)]]);
    // Wholly outside, or NaN: nothing.
    assert!(clip(&[(11.0, 0.0), (20.0, 5.0), (11.0, 9.0)]).is_empty());
    assert!(clip(&[(f64::NAN, 1.0), (2.0, 2.0)]).is_empty());
    // A NaN in the middle breaks the path.
    assert_eq!(
        clip(&[
            (1.0, 1.0),
            (2.0, 2.0),
            (f64::NAN, 0.0),
            (3.0, 3.0),
            (4.0, 4.0)
        ])
        .len(),
        2
    );
    // One point: kept inside, dropped outside.
    assert_eq!(clip(&[(2.0, 2.0)]), vec![vec![(2.0, 2.0)]]);
    assert!(clip(&[(-2.0, 2.0)]).is_empty());
}
