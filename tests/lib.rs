//! Shared helpers live in the test binary; this crate exists to hold `tests/`.
