//! Which vector extension the lane loops run with, and the one macro that dispatches to it
//! (the crate's only `unsafe` code).

/// The vector extension the lane loops are compiled for, chosen per kernel when the
/// rasterizer is created ([`Isa::forward`], [`Isa::detect`]). Every choice computes bit-for-bit the same results (nothing is contracted
/// into fused multiply–adds or reordered); only the speed differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Isa {
    /// AVX-512F: one 8-lane register per quantity.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// AVX2: two 4-lane registers per quantity.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// Whatever the build targets (SSE2 on a default x86-64 build).
    Baseline,
}

impl Isa {
    /// For the forward: AVX2 where the CPU has it, even with AVX-512F (on this project's
    /// Xeon the forward ran 1.06–1.09× faster with AVX2; the backward 1.3–1.7× faster with
    /// AVX-512F, so it takes [`Isa::detect`]).
    pub(super) fn forward() -> Isa {
        match Isa::detect() {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => Isa::Avx2,
            isa => isa,
        }
    }

    /// The widest extension the CPU has.
    pub(super) fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }
}

/// Defines `$name`, which runs `$body` compiled for the extension in field `$isa` (the lane loops of
/// [`crate::distance`] and [`crate::logistic`] are `#[inline(always)]`, so they are
/// compiled into each version).
macro_rules! dispatched {
    ($(#[$doc:meta])* fn $name:ident(&mut self $(, $arg:ident: $ty:ty)*) => $body:ident on $isa:ident) => {
        $(#[$doc])*
        #[allow(unsafe_code)]
        fn $name(&mut self $(, $arg: $ty)*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512(r: &mut SoftRaster $(, $arg: $ty)*) {
                    r.$body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                fn avx2(r: &mut SoftRaster $(, $arg: $ty)*) {
                    r.$body($($arg),*)
                }
                match self.$isa {
                    Isa::Avx512 if std::arch::is_x86_feature_detected!("avx512f") => {
                        // SAFETY: the CPU supports AVX-512F (checked in the guard), the
                        // only requirement of the `target_feature` function.
                        return unsafe { avx512(self $(, $arg)*) };
                    }
                    Isa::Avx2 if std::arch::is_x86_feature_detected!("avx2") => {
                        // SAFETY: the CPU supports AVX2 (checked in the guard).
                        return unsafe { avx2(self $(, $arg)*) };
                    }
                    _ => {}
                }
            }
            self.$body($($arg),*)
        }
    };
}
