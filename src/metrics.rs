//! Fusion-quality metrics (placeholder during build).
