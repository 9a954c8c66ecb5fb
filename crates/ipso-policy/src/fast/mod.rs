//! A dedicated inference path for the frozen U-Net in plain Rust (no autodiff).
