//! Nothing here: the interop test is `tests/interop.rs`.
