//! `cargo xtask <task>`: developer tasks that drive other toolchains.
fn main() {
    eprintln!("usage: cargo xtask cross");
    std::process::exit(2);
}
