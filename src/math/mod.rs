//! Mathematical building blocks with no knowledge of the vehicle: attitude representations,
//! the reference filters and their exact propagation, and the sliding-mode differentiator.

pub mod differentiator;
pub mod filter;
pub mod so3;
