//! The `vln` command.

fn main() {}
