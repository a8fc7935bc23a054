//! MCAP session tests: conformance files, round trips, damaged input, the Python reader.
//!
//! The conformance files are in `tests/data/mcap/` (sources and licence in its README); a
//! missing file fails the test with the path it tried.

// Test code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod bad_input;
mod cli;
mod common;
mod conformance;
mod python;
mod round_trip;
