//! The one palette of every figure and viewer: matplotlib's `tab10` without its grey (grey is the
//! figures' mesh and the infeasible samples' colour). Obstacle *i* has [`obstacle`]`(i)` in the
//! PNG figures (`sim::plots`) and in the Foxglove scene ([`super::scene`]).

/// The series colours (8-bit sRGB), in order: blue, orange, green, red, purple, brown, pink,
/// olive, cyan.
pub const SERIES: [[u8; 3]; 9] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
];

/// Series `i` of a figure (components x, y, z; rotors 1, 2, …), cycling through [`SERIES`].
#[must_use]
pub fn series(i: usize) -> [u8; 3] {
    SERIES[i % SERIES.len()]
}

/// The colour of obstacle `index` (0-based, the order of the scenario's or the tick's obstacles
/// and of the `clearance_*` columns) everywhere it is drawn. Nine distinct colours, none of
/// them black (the vehicle) or grey; past nine they repeat (obstacle 10 has obstacle 1's).
#[must_use]
pub fn obstacle(index: usize) -> [u8; 3] {
    series(index)
}

/// `rgb` with opacity `alpha` as RGBA in [0, 1] (the Foxglove schemas' colours).
#[must_use]
pub fn rgba(rgb: [u8; 3], alpha: f64) -> [f64; 4] {
    [
        f64::from(rgb[0]) / 255.0,
        f64::from(rgb[1]) / 255.0,
        f64::from(rgb[2]) / 255.0,
        alpha,
    ]
}
