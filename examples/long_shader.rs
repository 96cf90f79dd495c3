//! Print one of the long shaders the compile-time growth is measured on
//! (`tests/long_shaders`): `cargo run --release --example long_shader -- 4000 many`.

#[path = "../tests/long_shaders/mod.rs"]
mod long_shaders;

use long_shaders::{long_shader, Kind};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parsed = match args.as_slice() {
        [n, kind] => n.parse::<usize>().ok().zip(Kind::parse(kind)),
        _ => None,
    };
    match parsed {
        Some((n, kind)) if n > 0 => print!("{}", long_shader(n, kind)),
        _ => {
            eprintln!("usage: long_shader INSTRUCTIONS few|many");
            std::process::exit(2);
        }
    }
}
