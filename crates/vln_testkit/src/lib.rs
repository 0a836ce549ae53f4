//! Test harness: private roscore per test, child node processes, fixtures.
