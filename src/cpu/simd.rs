//! Runtime dispatch to code compiled for AVX2 + POPCNT when the CPU has them.
//!
//! The hot loops are written once as `#[inline(always)]` functions; [`dispatch!`] calls them
//! through a wrapper compiled with those features when available, so LLVM can use 256-bit lanes
//! and the POPCNT instruction. Integer results are identical; float code is not contracted into
//! FMA (Rust never does that implicitly), so float results are identical too.

/// True when the AVX2 + POPCNT build of a loop may run on this CPU.
#[inline]
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static FLAG: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *FLAG.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("popcnt")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dispatch!(name, fn body_fn(args...))` defines `name(args...)` that runs `body_fn` compiled
/// for AVX2 + POPCNT when available and for the baseline otherwise.
#[macro_export]
macro_rules! dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident => $body:ident ( $($arg:ident : $ty:ty),* $(,)? ) $(-> $ret:ty)?) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,popcnt")]
                unsafe fn fast($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                if $crate::cpu::simd::has_avx2() {
                    // SAFETY: the CPU supports AVX2 and POPCNT (checked at run time).
                    return unsafe { fast($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}
