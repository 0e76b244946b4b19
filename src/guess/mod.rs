//! Initial guess from a collision-free configuration-space path (placeholder).
