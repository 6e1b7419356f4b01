//! Eight `f32` lanes for the batched CPU kernels, at the widest instruction set this CPU runs:
//! one 256-bit AVX2 register where the CPU has AVX2 (found at run time), else
//! [`wide::f32x8`] (two SSE2 registers on x86_64, two NEON registers on aarch64).
//!
//! Both give the same bits lane by lane: addition, subtraction, multiplication, division and
//! square root are correctly rounded IEEE operations in every one of them, comparisons are the
//! ordered ones (false where a lane is NaN), and [`Lanes::max`] / [`Lanes::min`] keep
//! [`wide::f32x8`]'s rule for NaN (a NaN `rhs` gives `self`). No fused multiply-add is enabled,
//! so a product and a sum are rounded one by one as the shaders and the scalar code round them.
//!
//! A kernel is written once, generic over [`Lanes`], as a [`Kernel`]; [`run`] picks the lanes.
//! `TBN_SIMD=baseline` in the environment makes [`run`] use [`wide::f32x8`] everywhere, to
//! compare the two (the outputs are the same bits; the tests compare them).
//!
//! The one other instruction-set call the CPU path makes lives here too: [`prefetch`], a cache
//! hint.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

/// Asks the CPU to bring `item`'s cache line in ahead of its use (a hint: nothing is read, and
/// a line already there costs nothing). Nothing on targets other than x86_64.
#[inline(always)]
pub(crate) fn prefetch<T>(item: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `_mm_prefetch` needs SSE, which every x86_64 CPU has; a prefetch never faults and
    // reads nothing the program sees, and the address is that of a live reference.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((item as *const T).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = item;
}

/// Eight `f32` lanes; a mask is the same type with every bit of a lane set (true) or clear.
pub(crate) trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + BitAnd<Output = Self>
    + BitOr<Output = Self>
    + Not<Output = Self>
{
    /// Every lane `x`.
    fn splat(x: f32) -> Self;
    /// Lane `l` is `values[l]`.
    fn new(values: [f32; 8]) -> Self;
    /// The lanes, in order.
    fn to_array(self) -> [f32; 8];
    /// Lane-wise correctly rounded square root.
    fn sqrt(self) -> Self;
    /// Lane-wise absolute value (the sign bit cleared).
    fn abs(self) -> Self;
    /// Lane-wise maximum; where `rhs` is NaN, `self`.
    fn max(self, rhs: Self) -> Self;
    /// Lane-wise minimum; where `rhs` is NaN, `self`.
    fn min(self, rhs: Self) -> Self;
    /// The lanes that are NaN.
    fn is_nan(self) -> Self;
    /// `self == rhs`, ordered.
    fn simd_eq(self, rhs: Self) -> Self;
    /// `self < rhs`, ordered.
    fn simd_lt(self, rhs: Self) -> Self;
    /// `self <= rhs`, ordered.
    fn simd_le(self, rhs: Self) -> Self;
    /// `self > rhs`, ordered.
    fn simd_gt(self, rhs: Self) -> Self;
    /// `self >= rhs`, ordered.
    fn simd_ge(self, rhs: Self) -> Self;
    /// For mask `self`: the bits of `if_one` where the mask's are set, else `if_zero`'s.
    fn bitselect(self, if_one: Self, if_zero: Self) -> Self;
    /// Whether every lane of mask `self` is set.
    fn all(self) -> bool;
    /// Bit `l` set where lane `l` of mask `self` is.
    fn to_bitmask(self) -> u32;
}

/// A computation written over any [`Lanes`]; [`run`] runs it with the widest this CPU has.
/// `run`'s implementation (and every function it calls that should use the wide lanes) must
/// be `#[inline(always)]`, so that it is compiled into [`run`]'s AVX2 instantiation.
pub(crate) trait Kernel {
    /// What the kernel returns.
    type Output;
    /// The computation, with lanes `L`.
    fn run<L: Lanes>(self) -> Self::Output;
}

/// Runs `kernel` with AVX2 lanes where this CPU has AVX2 (and `TBN_SIMD` is not `baseline`),
/// else with [`wide::f32x8`].
pub(crate) fn run<K: Kernel>(kernel: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        return avx2::run(kernel);
    }
    kernel.run::<wide::f32x8>()
}

/// The lanes [`run`] uses on this machine: `"avx2"` or `"baseline"`.
pub(crate) fn in_use() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if avx2::available() {
        return "avx2";
    }
    "baseline"
}

/// Whether the environment asks for the baseline lanes (`TBN_SIMD=baseline`, read once), or
/// (in unit tests) [`with_each_kind`] does on this thread.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn baseline_requested() -> bool {
    #[cfg(test)]
    if BASELINE_HERE.with(std::cell::Cell::get) {
        return true;
    }
    static REQUESTED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REQUESTED.get_or_init(|| std::env::var("TBN_SIMD").is_ok_and(|v| v == "baseline"))
}

/// Eight 3-vectors, component-major, with the vector operations the kernels use; each is the
/// same IEEE operations in the same order as its scalar twin on [`glam::Vec3`]
/// (`crate::math::dot`'s order for [`Lanes3::dot`]). Written as `#[inline(always)]` methods, not
/// closures, so that a kernel's arithmetic is all inlined into [`run`]'s instantiation.
#[derive(Clone, Copy)]
pub(crate) struct Lanes3<L> {
    pub(crate) x: L,
    pub(crate) y: L,
    pub(crate) z: L,
}

impl<L: Lanes> Lanes3<L> {
    /// Rows `first..first + 3` of `rows` (one component of eight vectors per row).
    #[inline(always)]
    pub(crate) fn load(rows: &[[f32; 8]], first: usize) -> Self {
        Lanes3 {
            x: L::new(rows[first]),
            y: L::new(rows[first + 1]),
            z: L::new(rows[first + 2]),
        }
    }
    /// Vector `l` is `items[l]`.
    #[inline(always)]
    pub(crate) fn gather(items: &[[f32; 3]; 8]) -> Self {
        let component = |k: usize| -> [f32; 8] { std::array::from_fn(|l| items[l][k]) };
        Lanes3 {
            x: L::new(component(0)),
            y: L::new(component(1)),
            z: L::new(component(2)),
        }
    }
    /// `a · b`, summed left to right.
    #[inline(always)]
    pub(crate) fn dot(self, b: Self) -> L {
        self.x * b.x + self.y * b.y + self.z * b.z
    }
    /// `self - n (n · self)`: the part of `self` off unit `n`.
    #[inline(always)]
    pub(crate) fn in_plane(self, n: Self) -> Self {
        self - n * n.dot(self)
    }
    /// `max(|x|, |y|, |z|)`, in that order.
    #[inline(always)]
    pub(crate) fn max_abs(self) -> L {
        self.x.abs().max(self.y.abs()).max(self.z.abs())
    }
    /// The lanes whose three components are finite.
    #[inline(always)]
    pub(crate) fn finite(self) -> L {
        let infinity = L::splat(f32::INFINITY);
        self.x.abs().simd_lt(infinity)
            & self.y.abs().simd_lt(infinity)
            & self.z.abs().simd_lt(infinity)
    }
    /// `if_one` where `mask` is set, else `if_zero`.
    #[inline(always)]
    pub(crate) fn select(mask: L, if_one: Self, if_zero: Self) -> Self {
        Lanes3 {
            x: mask.bitselect(if_one.x, if_zero.x),
            y: mask.bitselect(if_one.y, if_zero.y),
            z: mask.bitselect(if_one.z, if_zero.z),
        }
    }
    /// `self` where `mask` is set, else zero.
    #[inline(always)]
    pub(crate) fn kept(self, mask: L) -> Self {
        let zero = L::splat(0.0);
        Self::select(
            mask,
            self,
            Lanes3 {
                x: zero,
                y: zero,
                z: zero,
            },
        )
    }
    /// The components, each as eight floats.
    #[inline(always)]
    pub(crate) fn to_arrays(self) -> [[f32; 8]; 3] {
        [self.x.to_array(), self.y.to_array(), self.z.to_array()]
    }
}

impl<L: Lanes> Sub for Lanes3<L> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        Lanes3 {
            x: self.x - b.x,
            y: self.y - b.y,
            z: self.z - b.z,
        }
    }
}

impl<L: Lanes> Mul<L> for Lanes3<L> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: L) -> Self {
        Lanes3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}

impl<L: Lanes> Div<L> for Lanes3<L> {
    type Output = Self;
    #[inline(always)]
    fn div(self, s: L) -> Self {
        Lanes3 {
            x: self.x / s,
            y: self.y / s,
            z: self.z / s,
        }
    }
}

#[cfg(test)]
thread_local! {
    /// Whether [`with_each_kind`] is running its baseline pass on this thread.
    static BASELINE_HERE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `check` with the baseline lanes, then with the widest this CPU has, for kernels that
/// it calls on this thread (not on other threads: a rayon pool's workers use the widest).
#[cfg(test)]
pub(crate) fn with_each_kind(mut check: impl FnMut(&'static str)) {
    BASELINE_HERE.with(|b| b.set(true));
    check(in_use());
    BASELINE_HERE.with(|b| b.set(false));
    check(in_use());
}

impl Lanes for wide::f32x8 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        wide::f32x8::splat(x)
    }
    #[inline(always)]
    fn new(values: [f32; 8]) -> Self {
        wide::f32x8::new(values)
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        wide::f32x8::to_array(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        wide::f32x8::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        wide::f32x8::abs(self)
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        wide::f32x8::max(self, rhs)
    }
    #[inline(always)]
    fn min(self, rhs: Self) -> Self {
        wide::f32x8::min(self, rhs)
    }
    #[inline(always)]
    fn is_nan(self) -> Self {
        wide::f32x8::is_nan(self)
    }
    #[inline(always)]
    fn simd_eq(self, rhs: Self) -> Self {
        wide::f32x8::simd_eq(self, rhs)
    }
    #[inline(always)]
    fn simd_lt(self, rhs: Self) -> Self {
        wide::f32x8::simd_lt(self, rhs)
    }
    #[inline(always)]
    fn simd_le(self, rhs: Self) -> Self {
        wide::f32x8::simd_le(self, rhs)
    }
    #[inline(always)]
    fn simd_gt(self, rhs: Self) -> Self {
        wide::f32x8::simd_gt(self, rhs)
    }
    #[inline(always)]
    fn simd_ge(self, rhs: Self) -> Self {
        wide::f32x8::simd_ge(self, rhs)
    }
    #[inline(always)]
    fn bitselect(self, if_one: Self, if_zero: Self) -> Self {
        wide::f32x8::bitselect(self, if_one, if_zero)
    }
    #[inline(always)]
    fn all(self) -> bool {
        wide::f32x8::all(self)
    }
    #[inline(always)]
    fn to_bitmask(self) -> u32 {
        wide::f32x8::to_bitmask(self)
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! [`Lanes`] in one AVX register, and the AVX2 instantiation of [`Kernel`]s.
    //!
    //! Soundness: [`Avx`] is private to this module and no function outside it returns one,
    //! so an `Avx` exists only inside [`run`]'s call of `kernel.run::<Avx>()`, which happens only
    //! after [`available`] found AVX2 on this CPU. Every intrinsic below needs at most AVX.

    use super::{Kernel, Lanes};
    use std::arch::x86_64::*;
    use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

    /// Whether this CPU has AVX2 and the environment does not ask for the baseline.
    pub(super) fn available() -> bool {
        std::is_x86_feature_detected!("avx2") && !super::baseline_requested()
    }

    /// `kernel` with [`Avx`] lanes. Only call after [`available`] returned true.
    pub(super) fn run<K: Kernel>(kernel: K) -> K::Output {
        debug_assert!(std::is_x86_feature_detected!("avx2"));
        // SAFETY: `run`'s only caller, `super::run`, calls it after `available()` found AVX2
        // on this CPU, which is what `with_avx2`'s target feature requires.
        unsafe { with_avx2(kernel) }
    }

    /// `kernel.run::<Avx>()` compiled for AVX2 (the kernel's `#[inline(always)]` code is
    /// compiled here, with the wide registers).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    unsafe fn with_avx2<K: Kernel>(kernel: K) -> K::Output {
        kernel.run::<Avx>()
    }

    /// Eight lanes in one AVX register.
    #[derive(Clone, Copy)]
    pub(super) struct Avx(__m256);

    /// Implements a binary operator with one AVX intrinsic.
    macro_rules! binary {
        ($trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for Avx {
                type Output = Avx;
                #[inline(always)]
                fn $method(self, rhs: Avx) -> Avx {
                    // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
                    Avx(unsafe { $intrinsic(self.0, rhs.0) })
                }
            }
        };
    }
    binary!(Add, add, _mm256_add_ps);
    binary!(Sub, sub, _mm256_sub_ps);
    binary!(Mul, mul, _mm256_mul_ps);
    binary!(Div, div, _mm256_div_ps);
    binary!(BitAnd, bitand, _mm256_and_ps);
    binary!(BitOr, bitor, _mm256_or_ps);

    impl Not for Avx {
        type Output = Avx;
        #[inline(always)]
        fn not(self) -> Avx {
            let ones = Avx::new([f32::from_bits(u32::MAX); 8]);
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            Avx(unsafe { _mm256_xor_ps(self.0, ones.0) })
        }
    }

    impl Avx {
        /// `_mm256_cmp_ps` with predicate `P`.
        #[inline(always)]
        fn compare<const P: i32>(self, rhs: Avx) -> Avx {
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            Avx(unsafe { _mm256_cmp_ps::<P>(self.0, rhs.0) })
        }
    }

    impl Lanes for Avx {
        #[inline(always)]
        fn splat(x: f32) -> Avx {
            // SAFETY: called only from kernels instantiated with `Avx`, which run only where
            // the CPU has AVX2 (module docs).
            Avx(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        fn new(values: [f32; 8]) -> Avx {
            // SAFETY: as `splat`'s; the load reads the eight floats of `values`, unaligned.
            Avx(unsafe { _mm256_loadu_ps(values.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut values = [0.0; 8];
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs); the store
            // writes the eight floats of `values`, unaligned.
            unsafe { _mm256_storeu_ps(values.as_mut_ptr(), self.0) };
            values
        }
        #[inline(always)]
        fn sqrt(self) -> Avx {
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            Avx(unsafe { _mm256_sqrt_ps(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Avx {
            self & Avx::new([f32::from_bits(i32::MAX as u32); 8])
        }
        #[inline(always)]
        fn max(self, rhs: Avx) -> Avx {
            // `vmaxps` gives its second operand where either is NaN, as SSE's `maxps`; a NaN
            // `rhs` gives `self`, as `wide::f32x8::max`.
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            let max = Avx(unsafe { _mm256_max_ps(self.0, rhs.0) });
            rhs.is_nan().bitselect(self, max)
        }
        #[inline(always)]
        fn min(self, rhs: Avx) -> Avx {
            // As `max`.
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            let min = Avx(unsafe { _mm256_min_ps(self.0, rhs.0) });
            rhs.is_nan().bitselect(self, min)
        }
        #[inline(always)]
        fn is_nan(self) -> Avx {
            self.compare::<_CMP_UNORD_Q>(self)
        }
        #[inline(always)]
        fn simd_eq(self, rhs: Avx) -> Avx {
            self.compare::<_CMP_EQ_OQ>(rhs)
        }
        #[inline(always)]
        fn simd_lt(self, rhs: Avx) -> Avx {
            self.compare::<_CMP_LT_OQ>(rhs)
        }
        #[inline(always)]
        fn simd_le(self, rhs: Avx) -> Avx {
            self.compare::<_CMP_LE_OQ>(rhs)
        }
        #[inline(always)]
        fn simd_gt(self, rhs: Avx) -> Avx {
            self.compare::<_CMP_GT_OQ>(rhs)
        }
        #[inline(always)]
        fn simd_ge(self, rhs: Avx) -> Avx {
            self.compare::<_CMP_GE_OQ>(rhs)
        }
        #[inline(always)]
        fn bitselect(self, if_one: Avx, if_zero: Avx) -> Avx {
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            Avx(unsafe {
                _mm256_or_ps(
                    _mm256_and_ps(if_one.0, self.0),
                    _mm256_andnot_ps(self.0, if_zero.0),
                )
            })
        }
        #[inline(always)]
        fn all(self) -> bool {
            self.to_bitmask() == 0xff
        }
        #[inline(always)]
        fn to_bitmask(self) -> u32 {
            // SAFETY: an `Avx` exists only where the CPU has AVX2 (module docs).
            unsafe { _mm256_movemask_ps(self.0) as u32 }
        }
    }

    #[cfg(test)]
    mod tests {
        use super::super::{Kernel, Lanes};

        /// Every operation of [`Lanes`] on both lane types, over values that include NaN,
        /// infinities, signed zeros, subnormals and the extremes: the same bits.
        struct Operations(Vec<[f32; 8]>);

        impl Kernel for Operations {
            type Output = Vec<Vec<u32>>;
            #[inline(always)]
            fn run<L: Lanes>(self) -> Vec<Vec<u32>> {
                let mut results = Vec::new();
                let bits = |v: L| v.to_array().map(f32::to_bits).to_vec();
                for (i, a) in self.0.iter().enumerate() {
                    let b = L::new(self.0[(i * 7 + 3) % self.0.len()]);
                    let a = L::new(*a);
                    for v in [
                        a + b,
                        a - b,
                        a * b,
                        a / b,
                        a & b,
                        a | b,
                        !a,
                        a.sqrt(),
                        a.abs(),
                        a.max(b),
                        a.min(b),
                        a.is_nan(),
                        a.simd_eq(b),
                        a.simd_lt(b),
                        a.simd_le(b),
                        a.simd_gt(b),
                        a.simd_ge(b),
                        a.simd_gt(b).bitselect(a, b),
                        L::splat(a.to_array()[0]),
                    ] {
                        results.push(bits(v));
                    }
                    results.push(vec![a.simd_gt(b).to_bitmask(), a.simd_le(b).all() as u32]);
                }
                results
            }
        }

        #[test]
        fn avx_lanes_give_the_bits_of_the_baseline() {
            if !std::is_x86_feature_detected!("avx2") {
                eprintln!("this CPU has no AVX2: only the baseline lanes exist here");
                return;
            }
            let special = [
                0.0,
                -0.0,
                1.0,
                -1.0,
                f32::NAN,
                -f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::MIN_POSITIVE,
                f32::from_bits(1),
                -f32::from_bits(3),
                f32::MAX,
                f32::MIN,
                1e-20,
                3.5e19,
                std::f32::consts::PI,
            ];
            // A deterministic mix of the special values and pseudo-random floats.
            let mut state = 0x2545_f491_u32;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                state
            };
            let values: Vec<[f32; 8]> = (0..512)
                .map(|_| {
                    std::array::from_fn(|_| {
                        let r = next();
                        if r % 3 == 0 {
                            special[(r >> 8) as usize % special.len()]
                        } else {
                            f32::from_bits(r)
                        }
                    })
                })
                .collect();
            let wide = Operations(values.clone()).run::<wide::f32x8>();
            let avx = super::run(Operations(values));
            assert_eq!(wide.len(), avx.len());
            for (i, (w, a)) in wide.iter().zip(&avx).enumerate() {
                assert_eq!(w, a, "operation {} of value {}", i % 20, i / 20);
            }
        }
    }
}
