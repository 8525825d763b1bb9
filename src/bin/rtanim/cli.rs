//! The command line of `rtanim`: one parser for the three subcommands. Options that mean the
//! same thing have the same name and value syntax everywhere (`--size WxH`, `--frames N`,
//! `--out`, `--scenes DIR`, `--quick`, `--scale TRIS`); values are checked while parsing, so a
//! bad one is a usage error (exit 2) naming the option.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Images above this are refused: the renderers hold a whole frame of rays and results.
pub const MAX_PIXELS: usize = 16 << 20;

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

/// Sizes a scenario the way the bench does; `bench` and `render` share these options.
#[derive(Args, Debug, Clone, Default)]
pub struct ScenarioSizing {
    /// Small scales (in `bench` also a small image and few frames): the whole `bench --all`
    /// in well under a minute
    #[arg(long)]
    pub quick: bool,
    /// Target triangle count of the tiled scenarios (static, deformable, incoherent,
    /// topology), e.g. 250000, 250k, 2.5M; hierarchical has fixed instance counts
    #[arg(long, value_name = "TRIS", value_parser = parse_count)]
    pub scale: Option<usize>,
    /// Folder with bunny.off, armadillo.off, camel.off, faerie.md2 [default: $RTANIM_SCENES,
    /// else ../shared/scenes beside the repository]
    #[arg(long, value_name = "DIR")]
    pub scenes: Option<PathBuf>,
}

/// An image size, `--size WxH`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub width: usize,
    pub height: usize,
}

/// `WxH`, both positive, at most [`MAX_PIXELS`] in all.
pub fn parse_size(s: &str) -> Result<Size, String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}' is not WxH (e.g. 640x360)"))?;
    let dim = |v: &str, what: &str| -> Result<usize, String> {
        match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("bad {what} '{v}': a positive whole number")),
        }
    };
    let (width, height) = (dim(w, "width")?, dim(h, "height")?);
    match width.checked_mul(height) {
        Some(n) if n <= MAX_PIXELS => Ok(Size { width, height }),
        _ => Err(format!("{width}x{height} is above 16 Mpixels")),
    }
}

/// A count that must be at least one (`--frames`).
pub fn parse_positive(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(format!("'{s}' is not a positive whole number")),
    }
}

/// A triangle count: `250000`, `250_000`, `250k`, `2.5M`.
pub fn parse_count(s: &str) -> Result<usize, String> {
    let bad = || format!("'{s}' is not a positive count (e.g. 250000, 250k, 2.5M)");
    let t = s.trim().replace('_', "").to_ascii_lowercase();
    let (num, mul) = match t.chars().last().ok_or_else(bad)? {
        'k' => (&t[..t.len() - 1], 1e3),
        'm' => (&t[..t.len() - 1], 1e6),
        _ => (&t[..], 1.0),
    };
    let v: f64 = num.parse().map_err(|_| bad())?;
    let n = v * mul;
    // Below one half rounds to zero triangles; 1e10 is far beyond what fits in memory.
    if (0.5..1e10).contains(&n) {
        Ok(n.round() as usize)
    } else {
        Err(bad())
    }
}

/// A comma-separated list, trimmed and lowercased, empty entries dropped, each entry checked.
pub fn parse_list<T>(s: &str, one: impl Fn(&str) -> Result<T, String>) -> Result<Vec<T>, String> {
    let v: Vec<T> = s
        .split(',')
        .map(|x| x.trim().to_ascii_lowercase())
        .filter(|x| !x.is_empty())
        .map(|x| one(&x))
        .collect::<Result<_, _>>()?;
    if v.is_empty() {
        return Err("an empty list".into());
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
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
