//! The command line of `rtanim`: one parser for the three subcommands. Options that mean the
//! same thing have the same name and value syntax everywhere (`--size WxH`, `--frames N`,
//! `--out`, `--scenes DIR`, `--quick`, `--scale TRIS`); values are checked while parsing, so a
//! bad one is a usage error (exit 2) naming the option.

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "rtanim",
    version,
    about = "Ray tracing animated scenes: the demo, the benchmark suite and a renderer",
    subcommand_required = true,
    arg_required_else_help = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Render the built-in animated scene to an animated GIF and print the per-frame table
    // A repeated option keeps its last value, as the hand-written parsers did.
    #[command(args_override_self = true)]
    Demo(crate::demo::Args),
    /// Replay animated scenarios in every engine, builder and update strategy (or one of the
    /// reference's tables) and report times, ray rates, CSV files and plots
    #[command(args_override_self = true)]
    Bench(crate::bench::options::Args),
    /// Render one image of a mesh file, or of a bench scenario at a frame, to a PNG
    #[command(args_override_self = true)]
    Render(crate::render_cmd::Args),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::*;
    use clap::error::ErrorKind;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("rtanim").chain(args.iter().copied()))
    }

    #[test]
    fn the_command_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn help_on_every_subcommand() {
        for sub in ["demo", "bench", "render"] {
            for flag in ["--help", "-h"] {
                let e = parse(&[sub, flag]).expect_err("help stops parsing");
                assert_eq!(e.kind(), ErrorKind::DisplayHelp, "{sub} {flag}");
                // Help goes to stdout with exit code 0.
                assert_eq!(e.exit_code(), 0, "{sub} {flag}");
                assert!(e.to_string().contains("Usage: rtanim "), "{sub}: {e}");
            }
        }
        let e = parse(&["help", "bench"]).expect_err("help subcommand");
        assert_eq!(e.kind(), ErrorKind::DisplayHelp);
    }

    #[test]
    fn no_subcommand_is_a_usage_error() {
        let e = parse(&[]).expect_err("a subcommand is required");
        assert_eq!(e.exit_code(), 2);
        let e = parse(&["draw"]).expect_err("unknown subcommand");
        assert_eq!(e.kind(), ErrorKind::InvalidSubcommand);
        assert_eq!(e.exit_code(), 2);
    }

    #[test]
    fn sizes() {
        assert_eq!(
            parse_size("640x360"),
            Ok(Size {
                width: 640,
                height: 360
            })
        );
        assert!(parse_size("640").is_err());
        assert!(parse_size("0x10").is_err());
        assert!(parse_size("10x-1").is_err());
        assert!(parse_size("8192x8192").is_err());
        assert!(parse_size("4096x4096").is_ok());
    }

    #[test]
    fn counts() {
        assert_eq!(parse_count("250000"), Ok(250_000));
        assert_eq!(parse_count("250_000"), Ok(250_000));
        assert_eq!(parse_count("250k"), Ok(250_000));
        assert_eq!(parse_count("2.5M"), Ok(2_500_000));
        for bad in ["", "0", "-3", "k", "1e12", "nan", "ten"] {
            assert!(parse_count(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn lists() {
        let up = |s: &str| Ok::<_, String>(s.to_string());
        assert_eq!(parse_list(" A, b,,", up), Ok(vec!["a".into(), "b".into()]));
        assert!(parse_list(",", up).is_err());
    }
}
