//! Lanes of f64 for stepping several envs at once, and the [`Real`] trait the step is
//! written against.
//!
//! The step is written once, generic over [`Real`], and instantiated for `f64` (one env)
//! and for [`Lanes`] (N envs side by side, structure of arrays). A [`Lanes`] operation is a
//! loop over its N elements, which the compiler turns into vector instructions (SSE2 on
//! any x86-64, AVX2 where the batch dispatches to a `target_feature` copy at run time).
//! Every operation is an IEEE basic operation (add, sub, mul, div, sqrt, compare, select)
//! done in the same order as in the scalar instantiation, and Rust never contracts a
//! multiply and an add into an FMA, so every lane gives the same bits as the scalar code:
//! results do not depend on the batch size, the lane width or the instruction set.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A scalar or a vector of f64 lanes.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// Number of lanes.
    const LANES: usize;
    /// The lanes as an array.
    type Array: Copy + std::ops::Index<usize, Output = f64>;
    /// The lanes as an array.
    fn to_array(self) -> Self::Array;
    /// Every lane equal to `x`.
    fn splat(x: f64) -> Self;
    /// Lane j.
    fn lane(self, j: usize) -> f64;
    /// Lanes from a function of the lane index.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// Lanes `at..at + LANES` of a column.
    fn load(col: &[f64], at: usize) -> Self;
    /// Writes the lanes to `col[at..at + LANES]`.
    fn store(self, col: &mut [f64], at: usize);
    /// |x| per lane.
    fn abs(self) -> Self;
    /// sqrt(x) per lane.
    fn sqrt(self) -> Self;
    /// floor(x) per lane.
    fn floor(self) -> Self;
    /// The magnitude of `self` with the sign of `sign`, per lane.
    fn copysign(self, sign: Self) -> Self;
    /// Per lane: `if x < lo { lo } else if x > hi { hi } else { x }` (as `f64::clamp`).
    fn clamp_to(self, lo: Self, hi: Self) -> Self;
    /// Per lane: `if a <= b { x } else { y }`.
    fn le_select(a: Self, b: Self, x: Self, y: Self) -> Self;
    /// Per lane: `if a > b { x } else { y }`.
    fn gt_select(a: Self, b: Self, x: Self, y: Self) -> Self;
    /// Whether some lane is > b.
    fn any_gt(self, b: f64) -> bool;
    /// Whether every lane is >= b.
    fn all_ge(self, b: f64) -> bool;

    /// A scalar function applied to each lane.
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Self::from_fn(|j| f(self.lane(j)))
    }
}

impl Real for f64 {
    const LANES: usize = 1;
    type Array = [f64; 1];
    #[inline(always)]
    fn to_array(self) -> [f64; 1] {
        [self]
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn lane(self, _j: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn load(col: &[f64], at: usize) -> Self {
        col[at]
    }
    #[inline(always)]
    fn store(self, col: &mut [f64], at: usize) {
        col[at] = self;
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn floor(self) -> Self {
        f64::floor(self)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        f64::copysign(self, sign)
    }
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        let x = if self < lo { lo } else { self };
        if x > hi {
            hi
        } else {
            x
        }
    }
    #[inline(always)]
    fn le_select(a: Self, b: Self, x: Self, y: Self) -> Self {
        if a <= b {
            x
        } else {
            y
        }
    }
    #[inline(always)]
    fn gt_select(a: Self, b: Self, x: Self, y: Self) -> Self {
        if a > b {
            x
        } else {
            y
        }
    }
    #[inline(always)]
    fn any_gt(self, b: f64) -> bool {
        self > b
    }
    #[inline(always)]
    fn all_ge(self, b: f64) -> bool {
        self >= b
    }
}

/// N f64 lanes, one per env.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Lanes<const N: usize>(pub [f64; N]);

/// The lane width of the batched step: 4 lanes fill one AVX2 register.
pub const WIDTH: usize = 4;

/// The lanes the batch steps with.
pub type V = Lanes<WIDTH>;

macro_rules! lanewise {
    ($Tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $Tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut r = self.0;
                for (a, b) in r.iter_mut().zip(o.0) {
                    *a $op b;
                }
                Self(r)
            }
        }
        impl<const N: usize> $Tr<f64> for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                let mut r = self.0;
                for a in r.iter_mut() {
                    *a $op o;
                }
                Self(r)
            }
        }
    };
}
lanewise!(Add, add, +=);
lanewise!(Sub, sub, -=);
lanewise!(Mul, mul, *=);
lanewise!(Div, div, /=);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut r = self.0;
        for a in r.iter_mut() {
            *a = -*a;
        }
        Self(r)
    }
}

impl<const N: usize> Real for Lanes<N> {
    const LANES: usize = N;
    type Array = [f64; N];
    #[inline(always)]
    fn to_array(self) -> [f64; N] {
        self.0
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self([x; N])
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        self.0[j]
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        let mut r = [0.0; N];
        for (j, x) in r.iter_mut().enumerate() {
            *x = f(j);
        }
        Self(r)
    }
    #[inline(always)]
    fn load(col: &[f64], at: usize) -> Self {
        let mut r = [0.0; N];
        r.copy_from_slice(&col[at..at + N]);
        Self(r)
    }
    #[inline(always)]
    fn store(self, col: &mut [f64], at: usize) {
        col[at..at + N].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn abs(self) -> Self {
        let mut r = self.0;
        for a in r.iter_mut() {
            *a = a.abs();
        }
        Self(r)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let mut r = self.0;
        for a in r.iter_mut() {
            *a = a.sqrt();
        }
        Self(r)
    }
    #[inline(always)]
    fn floor(self) -> Self {
        let mut r = self.0;
        for a in r.iter_mut() {
            *a = a.floor();
        }
        Self(r)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        let mut r = self.0;
        for (a, s) in r.iter_mut().zip(sign.0) {
            *a = a.copysign(s);
        }
        Self(r)
    }
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        let mut r = self.0;
        for ((x, l), h) in r.iter_mut().zip(lo.0).zip(hi.0) {
            *x = f64::clamp_to(*x, l, h);
        }
        Self(r)
    }
    #[inline(always)]
    fn le_select(a: Self, b: Self, x: Self, y: Self) -> Self {
        let mut r = y.0;
        for (j, v) in r.iter_mut().enumerate() {
            *v = f64::le_select(a.0[j], b.0[j], x.0[j], *v);
        }
        Self(r)
    }
    #[inline(always)]
    fn gt_select(a: Self, b: Self, x: Self, y: Self) -> Self {
        let mut r = y.0;
        for (j, v) in r.iter_mut().enumerate() {
            *v = f64::gt_select(a.0[j], b.0[j], x.0[j], *v);
        }
        Self(r)
    }
    #[inline(always)]
    fn any_gt(self, b: f64) -> bool {
        self.0.iter().fold(false, |acc, &a| acc | (a > b))
    }
    #[inline(always)]
    fn all_ge(self, b: f64) -> bool {
        self.0.iter().fold(true, |acc, &a| acc & (a >= b))
    }
}

/// Four lanes in one AVX register, for the copy of the step compiled for AVX2.
///
/// Crate-private and used only inside functions the batch calls after checking that the
/// CPU has AVX2 (the intrinsics are unsound on a CPU without AVX).
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx {
    use super::Real;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// 4 K f64 lanes in K `__m256d`: with K > 1, K independent dependency chains for the
    /// out-of-order core to overlap.
    #[derive(Debug, Clone, Copy)]
    #[repr(transparent)]
    pub(crate) struct Avx<const K: usize>([__m256d; K]);

    impl<const K: usize> Avx<K> {
        #[inline(always)]
        fn zip(self, o: Self, f: impl Fn(__m256d, __m256d) -> __m256d) -> Self {
            let mut r = self.0;
            for (a, b) in r.iter_mut().zip(o.0) {
                *a = f(*a, b);
            }
            Self(r)
        }
        #[inline(always)]
        fn each(self, f: impl Fn(__m256d) -> __m256d) -> Self {
            let mut r = self.0;
            for a in r.iter_mut() {
                *a = f(*a);
            }
            Self(r)
        }
    }

    macro_rules! op {
        ($Tr:ident, $f:ident, $intr:ident) => {
            impl<const K: usize> $Tr for Avx<K> {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    // SAFETY: Avx exists only where the CPU has AVX (module docs).
                    self.zip(o, |a, b| unsafe { $intr(a, b) })
                }
            }
            impl<const K: usize> $Tr<f64> for Avx<K> {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: f64) -> Self {
                    self.$f(Self::splat(o))
                }
            }
        };
    }
    op!(Add, add, _mm256_add_pd);
    op!(Sub, sub, _mm256_sub_pd);
    op!(Mul, mul, _mm256_mul_pd);
    op!(Div, div, _mm256_div_pd);

    impl<const K: usize> Neg for Avx<K> {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            // SAFETY: as above. Flipping the sign bit is what scalar negation does.
            self.each(|a| unsafe { _mm256_xor_pd(a, _mm256_set1_pd(-0.0)) })
        }
    }

    #[inline(always)]
    fn blend<const CMP: i32, const K: usize>(a: Avx<K>, b: Avx<K>, x: Avx<K>, y: Avx<K>) -> Avx<K> {
        let mut r = y.0;
        for (k, v) in r.iter_mut().enumerate() {
            // SAFETY: as above. Ordered, quiet predicates: false where a lane is NaN, as
            // the scalar comparison operators.
            *v = unsafe { _mm256_blendv_pd(*v, x.0[k], _mm256_cmp_pd::<CMP>(a.0[k], b.0[k])) };
        }
        Avx(r)
    }

    /// The comparison's lanes as bits, 4 per register.
    #[inline(always)]
    fn mask<const CMP: i32, const K: usize>(a: Avx<K>, b: f64) -> u32 {
        let mut m = 0u32;
        for k in 0..K {
            // SAFETY: as above.
            let bits =
                unsafe { _mm256_movemask_pd(_mm256_cmp_pd::<CMP>(a.0[k], _mm256_set1_pd(b))) };
            m |= (bits as u32) << (4 * k);
        }
        m
    }

    /// The lanes of an [`Avx`] as an array.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct AvxArray<const K: usize>([[f64; 4]; K]);

    impl<const K: usize> std::ops::Index<usize> for AvxArray<K> {
        type Output = f64;
        #[inline(always)]
        fn index(&self, j: usize) -> &f64 {
            &self.0[j / 4][j % 4]
        }
    }

    impl<const K: usize> Real for Avx<K> {
        const LANES: usize = 4 * K;
        type Array = AvxArray<K>;
        #[inline(always)]
        fn to_array(self) -> AvxArray<K> {
            let mut r = [[0.0; 4]; K];
            for (a, v) in r.iter_mut().zip(self.0) {
                // SAFETY: as above; `a` holds 4 f64.
                unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
            }
            AvxArray(r)
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            // SAFETY: as above.
            Self([unsafe { _mm256_set1_pd(x) }; K])
        }
        #[inline(always)]
        fn lane(self, j: usize) -> f64 {
            let mut r = [0.0; 4];
            // SAFETY: as above; `r` holds 4 f64.
            unsafe { _mm256_storeu_pd(r.as_mut_ptr(), self.0[j / 4]) };
            r[j % 4]
        }
        #[inline(always)]
        fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
            let mut r = Self::splat(0.0).0;
            for (k, v) in r.iter_mut().enumerate() {
                let a = [f(4 * k), f(4 * k + 1), f(4 * k + 2), f(4 * k + 3)];
                // SAFETY: as above; `a` holds 4 f64.
                *v = unsafe { _mm256_loadu_pd(a.as_ptr()) };
            }
            Self(r)
        }
        #[inline(always)]
        fn load(col: &[f64], at: usize) -> Self {
            let c = &col[at..at + 4 * K];
            let mut r = Self::splat(0.0).0;
            for (k, v) in r.iter_mut().enumerate() {
                // SAFETY: as above; `c` holds 4 K f64 (unaligned loads).
                *v = unsafe { _mm256_loadu_pd(c.as_ptr().add(4 * k)) };
            }
            Self(r)
        }
        #[inline(always)]
        fn store(self, col: &mut [f64], at: usize) {
            let c = &mut col[at..at + 4 * K];
            for k in 0..K {
                // SAFETY: as above; `c` holds 4 K f64 (unaligned stores).
                unsafe { _mm256_storeu_pd(c.as_mut_ptr().add(4 * k), self.0[k]) }
            }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            // SAFETY: as above. Clearing the sign bit is f64::abs.
            self.each(|a| unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), a) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: as above. Correctly rounded, as f64::sqrt.
            self.each(|a| unsafe { _mm256_sqrt_pd(a) })
        }
        #[inline(always)]
        fn floor(self) -> Self {
            // SAFETY: as above. Rounding toward -inf is f64::floor.
            self.each(|a| unsafe {
                _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(a)
            })
        }
        #[inline(always)]
        fn copysign(self, sign: Self) -> Self {
            // SAFETY: as above. Magnitude bits of self, sign bit of sign: f64::copysign.
            self.zip(sign, |a, s| unsafe {
                let m = _mm256_set1_pd(-0.0);
                _mm256_or_pd(_mm256_andnot_pd(m, a), _mm256_and_pd(m, s))
            })
        }
        #[inline(always)]
        fn clamp_to(self, lo: Self, hi: Self) -> Self {
            let x = blend::<_CMP_LT_OQ, K>(self, lo, lo, self);
            blend::<_CMP_GT_OQ, K>(x, hi, hi, x)
        }
        #[inline(always)]
        fn le_select(a: Self, b: Self, x: Self, y: Self) -> Self {
            blend::<_CMP_LE_OQ, K>(a, b, x, y)
        }
        #[inline(always)]
        fn gt_select(a: Self, b: Self, x: Self, y: Self) -> Self {
            blend::<_CMP_GT_OQ, K>(a, b, x, y)
        }
        #[inline(always)]
        fn any_gt(self, b: f64) -> bool {
            mask::<_CMP_GT_OQ, K>(self, b) != 0
        }
        #[inline(always)]
        fn all_ge(self, b: f64) -> bool {
            let all = if K >= 8 {
                u32::MAX
            } else {
                (1u32 << (4 * K)) - 1
            };
            mask::<_CMP_GE_OQ, K>(self, b) == all
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Same value: equal bits, or both NaN (IEEE leaves the payload of a NaN open, and
    /// constant folding and the CPU pick different ones).
    fn same(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    const XS: [f64; 8] = [-1.5, 0.25, 3.0, -0.0, 1e300, f64::NAN, -2.5, 7.75];
    const YS: [f64; 8] = [2.0, 0.25, -7.0, 0.0, -1e300, 1.0, -2.5, f64::INFINITY];

    fn check<T: Real>() {
        let n = T::LANES;
        let at = |k: usize| std::hint::black_box(k % 8);
        let a = T::from_fn(|j| XS[at(j)]);
        let b = T::from_fn(|j| YS[at(j)]);
        for j in 0..n {
            let (x, y) = (XS[at(j)], YS[at(j)]);
            assert!(same(a.lane(j), x));
            assert!(same((a + b).lane(j), x + y), "add lane {j}");
            assert!(same((a - b).lane(j), x - y), "sub lane {j}");
            assert!(same((a * b).lane(j), x * y), "mul lane {j}");
            assert!(same((a / b).lane(j), x / y), "div lane {j}");
            assert!(same((a * 0.5).lane(j), x * 0.5), "mul f64 lane {j}");
            assert!(same((-a).lane(j), -x), "neg lane {j}");
            assert!(same(a.abs().lane(j), x.abs()), "abs lane {j}");
            assert!(same(a.sqrt().lane(j), x.sqrt()), "sqrt lane {j}");
            assert!(same(a.floor().lane(j), x.floor()), "floor lane {j}");
            assert!(
                same(a.copysign(b).lane(j), x.copysign(y)),
                "copysign lane {j}"
            );
            let lim = b.abs();
            assert!(
                same(
                    a.clamp_to(-lim, lim).lane(j),
                    f64::clamp_to(x, -y.abs(), y.abs())
                ),
                "clamp lane {j}"
            );
            if !x.is_nan() && !y.is_nan() {
                assert!(same(
                    f64::clamp_to(x, -y.abs(), y.abs()),
                    x.clamp(-y.abs(), y.abs())
                ));
            }
            let le = if x <= y { x } else { y };
            assert!(
                same(T::le_select(a, b, a, b).lane(j), le),
                "le_select lane {j}"
            );
            let gt = if x > y { x } else { y };
            assert!(
                same(T::gt_select(a, b, a, b).lane(j), gt),
                "gt_select lane {j}"
            );
        }
        let xs: Vec<f64> = (0..n).map(|j| XS[at(j)]).collect();
        for t in [-2.0, 0.0, 0.25, 3.0, 1e301] {
            assert_eq!(a.any_gt(t), xs.iter().any(|&x| x > t), "any_gt {t}");
            assert_eq!(a.all_ge(t), xs.iter().all(|&x| x >= t), "all_ge {t}");
        }
        let mut col = vec![0.0; n + 2];
        a.store(&mut col, 1);
        let back = T::load(&col, 1);
        let arr = a.to_array();
        for j in 0..n {
            assert!(same(arr[j], XS[at(j)]));
            assert!(same(back.lane(j), XS[at(j)]));
            assert!(same(a.map(|v| v * 3.0).lane(j), XS[at(j)] * 3.0));
        }
    }

    #[test]
    fn lanes_agree_with_the_scalar_ops() {
        check::<f64>();
        check::<Lanes<4>>();
        check::<Lanes<8>>();
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_lanes_agree_with_the_scalar_ops() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: the AVX lanes are never used here");
            return;
        }
        // SAFETY: the CPU has AVX2 (checked above).
        unsafe { check_avx() }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn check_avx() {
        check::<avx::Avx<1>>();
        check::<avx::Avx<2>>();
    }
}
