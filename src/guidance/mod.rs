//! Guidance: what the vehicle is asked to fly. This module holds the parts every guidance mode
//! shares — the preferred velocity toward the goal and the heading unwrapping — used directly by
//! the `track` scenario (no obstacles) and, later, by the robust CCO sampler.

pub mod preferred;
