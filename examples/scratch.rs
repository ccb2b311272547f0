use ccoguide::guidance::{Guidance, GuidanceParams, Mode};
use ccoguide::model::vehicle::Vehicle;
fn main() {
    let v = Vehicle::quad_x();
    let t = std::time::Instant::now();
    for _ in 0..10 {
        let _ = Guidance::new(Mode::Robust, GuidanceParams::default(), &v, 0.05).unwrap();
    }
    println!("Guidance::new {:?}", t.elapsed() / 10);
}
