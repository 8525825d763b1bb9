//! The instruction set the kernels run with, detected once at run time; `RTANIM_SIMD` narrows
//! it for tests and comparisons. Every engine dispatches on it.

use std::sync::OnceLock;

/// Instruction set of the SIMD kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    Scalar,
    Sse2,
    Avx2,
}

impl Isa {
    /// The best one this CPU supports; `RTANIM_SIMD=scalar|sse2|avx2` narrows it (for testing
    /// and comparisons; a request the CPU cannot honour falls back to the detected one).
    pub fn detect() -> Isa {
        static ISA: OnceLock<Isa> = OnceLock::new();
        *ISA.get_or_init(|| {
            let best = best_supported();
            match std::env::var("RTANIM_SIMD").as_deref() {
                Ok("scalar") => Isa::Scalar,
                Ok("sse2") if best != Isa::Scalar => Isa::Sse2,
                _ => best,
            }
        })
    }

    /// Every instruction set this CPU can run, narrowest first.
    #[cfg(test)]
    pub fn all_supported() -> Vec<Isa> {
        let best = best_supported();
        [Isa::Scalar, Isa::Sse2, Isa::Avx2]
            .into_iter()
            .filter(|&i| i as u8 <= best as u8)
            .collect()
    }
}

fn best_supported() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            return Isa::Avx2;
        }
        Isa::Sse2
    }
    #[cfg(not(target_arch = "x86_64"))]
    Isa::Scalar
}

/// For tests of the AVX2 kernels: whether they can run here. When they cannot, says so, and
/// fails if `RTANIM_REQUIRE_AVX2` is set (CI sets it on machines with AVX2, so a test that
/// silently skipped the AVX2 path there would be red, not green).
#[cfg(test)]
pub(crate) fn avx2_or_skip(test: &str) -> bool {
    if Isa::detect() == Isa::Avx2 {
        return true;
    }
    assert!(
        std::env::var_os("RTANIM_REQUIRE_AVX2").is_none(),
        "{test}: RTANIM_REQUIRE_AVX2 is set but the AVX2 path cannot run (CPU: {:?}, RTANIM_SIMD: {:?})",
        best_supported(),
        std::env::var("RTANIM_SIMD").ok()
    );
    eprintln!("{test}: skipped, needs AVX2 (the CPU or RTANIM_SIMD does not provide it)");
    false
}
