//! `rtanim`: the demo and tools built on the library.
//!
//! ```text
//! rtanim demo [--frames N] [--size WxH] [--out FILE.gif] [--png DIR]
//! ```

mod demo;
mod render;

use std::process::ExitCode;

fn usage() -> ExitCode {
    eprintln!("usage: rtanim demo [--frames N] [--size WxH] [--out FILE.gif] [--png DIR]");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("demo") => match demo::Options::parse(&args[1..]) {
            Ok(o) => match demo::run(&o) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("rtanim demo: {e}");
                    ExitCode::FAILURE
                }
            },
            Err(e) => {
                eprintln!("rtanim demo: {e}");
                usage()
            }
        },
        _ => usage(),
    }
}
