//! The `sdftrack` command.
fn main() {
    println!("sdftrack {}", env!("CARGO_PKG_VERSION"));
}
