//! `rtanim`: the demo and tools built on the library.
//!
//! ```text
//! rtanim demo [--frames N] [--size WxH] [--out FILE.gif] [--png DIR]
//! rtanim bench [--scenario LIST] [--all] [--quick] [--embree] [--table4|--table2|--table3] ...
//! rtanim render FILE|SCENARIO [--frame N] [--size WxH] [--camera ...] [--out FILE.png]
//! ```
//!
//! `rtanim <subcommand> --help` lists every option. Bad usage exits with 2, a run that fails
//! with 1.

mod args;
mod bench;
mod cli;
mod demo;
mod render;
mod render_cmd;

use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::{CommandFactory, Parser};

use cli::{Cli, Cmd};

/// A usage error found after parsing (options that conflict only in combination), reported
/// the way clap reports its own: the subcommand's usage line, exit code 2.
fn usage_error(sub: &str, msg: String) -> ! {
    let mut cmd = Cli::command();
    cmd.build();
    let sub = cmd.find_subcommand_mut(sub).expect("the subcommand exists");
    sub.error(ErrorKind::ArgumentConflict, msg).exit()
}

fn finish(name: &str, r: Result<(), String>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rtanim {name}: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    match Cli::parse().cmd {
        Cmd::Demo(a) => finish("demo", demo::run(&a).map_err(|e| e.to_string())),
        Cmd::Bench(a) => match a.into_options() {
            Ok(o) => finish("bench", bench::run(o)),
            Err(e) => usage_error("bench", e),
        },
        Cmd::Render(a) => finish("render", render_cmd::run(a)),
    }
}
