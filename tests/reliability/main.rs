//! Issue 12's end-to-end tests, in one test binary (one link of the real
//! binaries' dependencies instead of four):
//!
//! - [`secure`]: both secure profiles against strangers and forgers;
//! - [`campaign`]: garbage on every key (10 000 payloads; 100 000 ignored);
//! - [`soak`]: five flights against the same sim and air;
//! - [`bad_input`]: files and arguments with errors, refused before
//!   anything starts.
//!
//! `cargo test --test reliability` (RELIABILITY.md has the figures).

#[path = "../support/mod.rs"]
mod support;

mod bad_input;
mod campaign;
mod secure;
mod soak;
