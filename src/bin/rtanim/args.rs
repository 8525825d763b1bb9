//! Option values every subcommand parses the same way: sizes, counts, lists, the scenario
//! sizing `bench` and `render` share.

use std::path::PathBuf;

use clap::Args;

/// Images above this are refused: the renderers hold a whole frame of rays and results.
pub const MAX_PIXELS: usize = 16 << 20;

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

/// Parses `args` as one subcommand's options alone, as `rtanim` does (a repeated option
/// keeps its last value): for each subcommand's own tests.
#[cfg(test)]
pub fn parse_only<A: Args + clap::FromArgMatches>(
    name: &'static str,
    args: &[&str],
) -> Result<A, clap::Error> {
    let cmd = A::augment_args(clap::Command::new(name).args_override_self(true));
    let m = cmd.try_get_matches_from(std::iter::once(name).chain(args.iter().copied()))?;
    A::from_arg_matches(&m)
}
