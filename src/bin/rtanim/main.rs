//! `rtanim`: the demo and tools built on the library.
//!
//! ```text
//! rtanim demo [--frames N] [--size WxH] [--out FILE.gif] [--png DIR]
//! rtanim bench [--scenario NAME[,NAME]] [--all] [--quick] [--embree] ...   (rtanim bench --help)
//! rtanim render FILE|SCENARIO [--frame N] [--size WxH] [--camera ...] [--out FILE.png]
//! ```

mod bench;
mod demo;
mod render;
mod render_cmd;

use std::process::ExitCode;

fn usage_text() -> &'static str {
    "usage: rtanim demo [--frames N] [--size WxH] [--out FILE.gif] [--png DIR]   (rtanim demo --help)
       rtanim bench [options]     (rtanim bench --help)
       rtanim render FILE|SCENARIO [options]     (rtanim render --help)"
}

fn usage() -> ExitCode {
    eprintln!("{}", usage_text());
    ExitCode::from(2)
}

/// Ends a subcommand: its options did not parse (usage, exit 2; an empty message asks for
/// the usage on stdout), or it ran and failed (exit 1).
fn finish(name: &str, usage: &str, parsed: Result<Result<(), String>, String>) -> ExitCode {
    match parsed {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("rtanim {name}: {e}");
            ExitCode::FAILURE
        }
        Err(e) if e.is_empty() => {
            println!("{usage}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("rtanim {name}: {e}\n{usage}");
            ExitCode::from(2)
        }
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("demo") => {
            let parsed =
                demo::Options::parse(&args[1..]).map(|o| demo::run(&o).map_err(|e| e.to_string()));
            finish("demo", demo::USAGE, parsed)
        }
        Some("bench") => {
            let parsed = bench::options::Options::parse(&args[1..]).map(bench::run);
            finish("bench", bench::options::USAGE, parsed)
        }
        Some("render") => {
            let parsed = render_cmd::parse(&args[1..]).map(render_cmd::run);
            finish("render", render_cmd::USAGE, parsed)
        }
        Some("-h" | "--help" | "help") => {
            println!("{}", usage_text());
            ExitCode::SUCCESS
        }
        _ => usage(),
    }
}
