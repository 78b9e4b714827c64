//! [`F4`]: four f32 lanes for the 4-wide BVH, on SSE2 (baseline on every x86_64, so no
//! `target-cpu` flag and no run-time detection) or, on other architectures, a plain array
//! that the compiler may vectorise itself. Both implementations compute every lane with the
//! same IEEE single-precision operation as the scalar code would (no fused multiply-add), so a
//! 4-wide intersection gives bit-identical results to the scalar one.
//!
//! Lane masks ([`M4`]) are all-ones or all-zeros per lane; [`M4::bits`] packs them into the low
//! four bits of an integer, lane `k` in bit `k`.

#[cfg(target_arch = "x86_64")]
pub(crate) use sse2::F4;

#[cfg(not(target_arch = "x86_64"))]
pub(crate) use scalar::F4;

#[cfg(target_arch = "x86_64")]
// Since Rust 1.87 the value-only SSE2 intrinsics are safe to call where SSE2 is enabled (always
// on x86_64); the `unsafe` blocks keep the code building with the workspace's older minimum
// Rust, where they are `unsafe fn`.
#[allow(unused_unsafe)]
mod sse2 {
    use std::arch::x86_64::*;

    /// Four f32 lanes in one SSE register.
    #[derive(Copy, Clone, Debug)]
    #[repr(transparent)]
    pub(crate) struct F4(__m128);

    /// A per-lane mask (all bits set = true).
    #[derive(Copy, Clone, Debug)]
    #[repr(transparent)]
    pub(crate) struct M4(__m128);

    impl F4 {
        /// All lanes `x`.
        #[inline(always)]
        pub(crate) fn splat(x: f32) -> F4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            F4(unsafe { _mm_set1_ps(x) })
        }

        /// Lanes `a[0]..a[3]`.
        #[inline(always)]
        pub(crate) fn from_array(a: [f32; 4]) -> F4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value
            // (`_mm_set_ps` takes the highest lane first).
            F4(unsafe { _mm_set_ps(a[3], a[2], a[1], a[0]) })
        }

        /// The lanes as an array.
        #[inline(always)]
        pub(crate) fn to_array(self) -> [f32; 4] {
            // SAFETY: `__m128` and `[f32; 4]` have the same size (16 bytes) and every bit
            // pattern is a valid value of both, so the transmute is a plain reinterpretation.
            unsafe { std::mem::transmute::<__m128, [f32; 4]>(self.0) }
        }

        /// Lane-wise minimum; returns `b`'s lane when either lane is NaN (`minps`).
        #[inline(always)]
        pub(crate) fn min(self, b: F4) -> F4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            F4(unsafe { _mm_min_ps(self.0, b.0) })
        }

        /// Lane-wise maximum; returns `b`'s lane when either lane is NaN (`maxps`).
        #[inline(always)]
        pub(crate) fn max(self, b: F4) -> F4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            F4(unsafe { _mm_max_ps(self.0, b.0) })
        }

        /// Lane-wise absolute value (clears the sign bit).
        #[inline(always)]
        pub(crate) fn abs(self) -> F4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsics only compute values.
            F4(unsafe { _mm_andnot_ps(_mm_set1_ps(-0.0), self.0) })
        }

        /// The smallest lane (NaN-free input assumed).
        #[inline(always)]
        pub(crate) fn hmin(self) -> f32 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsics only compute values.
            unsafe {
                let a = _mm_min_ps(self.0, _mm_shuffle_ps::<0b01_00_11_10>(self.0, self.0));
                let b = _mm_min_ps(a, _mm_shuffle_ps::<0b10_11_00_01>(a, a));
                _mm_cvtss_f32(b)
            }
        }

        /// `self < b` per lane (false if either is NaN).
        #[inline(always)]
        pub(crate) fn lt(self, b: F4) -> M4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            M4(unsafe { _mm_cmplt_ps(self.0, b.0) })
        }

        /// `self <= b` per lane (false if either is NaN).
        #[inline(always)]
        pub(crate) fn le(self, b: F4) -> M4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            M4(unsafe { _mm_cmple_ps(self.0, b.0) })
        }

        /// `self == b` per lane (false if either is NaN).
        #[inline(always)]
        pub(crate) fn eq(self, b: F4) -> M4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            M4(unsafe { _mm_cmpeq_ps(self.0, b.0) })
        }

        /// Lane `k` of `self` where `m` is set, else of `other`.
        #[inline(always)]
        pub(crate) fn select(m: M4, a: F4, other: F4) -> F4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsics only compute values.
            F4(unsafe { _mm_or_ps(_mm_and_ps(m.0, a.0), _mm_andnot_ps(m.0, other.0)) })
        }
    }

    impl M4 {
        /// Lane `k` set where both are.
        #[inline(always)]
        pub(crate) fn and(self, b: M4) -> M4 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            M4(unsafe { _mm_and_ps(self.0, b.0) })
        }

        /// Lane `k` in bit `k`.
        #[inline(always)]
        pub(crate) fn bits(self) -> u32 {
            // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes a value.
            (unsafe { _mm_movemask_ps(self.0) }) as u32
        }
    }

    macro_rules! binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl std::ops::$tr for F4 {
                type Output = F4;
                #[inline(always)]
                fn $f(self, b: F4) -> F4 {
                    // SAFETY: SSE2 is part of the x86_64 baseline; the intrinsic only computes
                    // a value.
                    F4(unsafe { $intr(self.0, b.0) })
                }
            }
        };
    }
    binop!(Add, add, _mm_add_ps);
    binop!(Sub, sub, _mm_sub_ps);
    binop!(Mul, mul, _mm_mul_ps);
    binop!(Div, div, _mm_div_ps);
}

/// The portable implementation: the SSE2 semantics lane by lane. Compiled everywhere so that
/// the tests can check it against the SSE2 one on x86_64.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
pub(crate) mod scalar {
    /// Four f32 lanes.
    #[derive(Copy, Clone, Debug)]
    #[repr(C, align(16))]
    pub(crate) struct F4([f32; 4]);

    /// A per-lane mask.
    #[derive(Copy, Clone, Debug)]
    pub(crate) struct M4([bool; 4]);

    #[inline(always)]
    fn map2(a: [f32; 4], b: [f32; 4], f: impl Fn(f32, f32) -> f32) -> F4 {
        F4([f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])])
    }

    #[inline(always)]
    fn cmp(a: [f32; 4], b: [f32; 4], f: impl Fn(f32, f32) -> bool) -> M4 {
        M4([f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])])
    }

    impl F4 {
        /// All lanes `x`.
        #[inline(always)]
        pub(crate) fn splat(x: f32) -> F4 {
            F4([x; 4])
        }

        /// Lanes `a[0]..a[3]`.
        #[inline(always)]
        pub(crate) fn from_array(a: [f32; 4]) -> F4 {
            F4(a)
        }

        /// The lanes as an array.
        #[inline(always)]
        pub(crate) fn to_array(self) -> [f32; 4] {
            self.0
        }

        /// Lane-wise minimum; `b`'s lane when either is NaN (as `minps`).
        #[inline(always)]
        pub(crate) fn min(self, b: F4) -> F4 {
            map2(self.0, b.0, |x, y| if x < y { x } else { y })
        }

        /// Lane-wise maximum; `b`'s lane when either is NaN (as `maxps`).
        #[inline(always)]
        pub(crate) fn max(self, b: F4) -> F4 {
            map2(self.0, b.0, |x, y| if x > y { x } else { y })
        }

        /// Lane-wise absolute value.
        #[inline(always)]
        pub(crate) fn abs(self) -> F4 {
            F4(self.0.map(f32::abs))
        }

        /// The smallest lane (NaN-free input assumed).
        #[inline(always)]
        pub(crate) fn hmin(self) -> f32 {
            let m = |x: f32, y: f32| if x < y { x } else { y };
            m(m(self.0[0], self.0[2]), m(self.0[1], self.0[3]))
        }

        /// `self < b` per lane.
        #[inline(always)]
        pub(crate) fn lt(self, b: F4) -> M4 {
            cmp(self.0, b.0, |x, y| x < y)
        }

        /// `self <= b` per lane.
        #[inline(always)]
        pub(crate) fn le(self, b: F4) -> M4 {
            cmp(self.0, b.0, |x, y| x <= y)
        }

        /// `self == b` per lane.
        #[inline(always)]
        pub(crate) fn eq(self, b: F4) -> M4 {
            cmp(self.0, b.0, |x, y| x == y)
        }

        /// Lane `k` of `a` where `m` is set, else of `other`.
        #[inline(always)]
        pub(crate) fn select(m: M4, a: F4, other: F4) -> F4 {
            F4(std::array::from_fn(|k| if m.0[k] { a.0[k] } else { other.0[k] }))
        }
    }

    impl M4 {
        /// Lane `k` set where both are.
        #[inline(always)]
        pub(crate) fn and(self, b: M4) -> M4 {
            M4(std::array::from_fn(|k| self.0[k] & b.0[k]))
        }

        /// Lane `k` in bit `k`.
        #[inline(always)]
        pub(crate) fn bits(self) -> u32 {
            (0..4).fold(0, |acc, k| acc | ((self.0[k] as u32) << k))
        }
    }

    macro_rules! binop {
        ($tr:ident, $f:ident, $op:tt) => {
            impl std::ops::$tr for F4 {
                type Output = F4;
                #[inline(always)]
                fn $f(self, b: F4) -> F4 {
                    map2(self.0, b.0, |x, y| x $op y)
                }
            }
        };
    }
    binop!(Add, add, +);
    binop!(Sub, sub, -);
    binop!(Mul, mul, *);
    binop!(Div, div, /);
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::{scalar, sse2};
    use rand::{Rng, SeedableRng};

    /// Values that exercise the edge cases the BVH relies on: signed zeros, infinities, the
    /// capped reciprocal, tiny and huge magnitudes.
    const SPECIAL: [f32; 12] = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        1e30,
        -1e30,
        1e-12,
        -3.5e-38,
        f32::MAX,
        0.1,
    ];

    fn lanes(rng: &mut rand::rngs::StdRng) -> [f32; 4] {
        std::array::from_fn(|_| {
            if rng.random_bool(0.3) {
                SPECIAL[rng.random_range(0..SPECIAL.len())]
            } else {
                rng.random_range(-10.0f32..10.0)
            }
        })
    }

    fn same(a: [f32; 4], b: [f32; 4]) -> bool {
        a.iter()
            .zip(&b)
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    #[test]
    fn scalar_fallback_matches_sse2_bit_for_bit() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for _ in 0..20_000 {
            let (a, b, c) = (lanes(&mut rng), lanes(&mut rng), lanes(&mut rng));
            let (sa, sb, sc) = (
                sse2::F4::from_array(a),
                sse2::F4::from_array(b),
                sse2::F4::from_array(c),
            );
            let (pa, pb, pc) = (
                scalar::F4::from_array(a),
                scalar::F4::from_array(b),
                scalar::F4::from_array(c),
            );
            assert!(same((sa + sb).to_array(), (pa + pb).to_array()), "{a:?} + {b:?}");
            assert!(same((sa - sb).to_array(), (pa - pb).to_array()), "{a:?} - {b:?}");
            assert!(same((sa * sb).to_array(), (pa * pb).to_array()), "{a:?} * {b:?}");
            assert!(same((sa / sb).to_array(), (pa / pb).to_array()), "{a:?} / {b:?}");
            assert!(same(sa.min(sb).to_array(), pa.min(pb).to_array()), "min {a:?} {b:?}");
            assert!(same(sa.max(sb).to_array(), pa.max(pb).to_array()), "max {a:?} {b:?}");
            assert!(same(sa.abs().to_array(), pa.abs().to_array()), "abs {a:?}");
            assert_eq!(sa.lt(sb).bits(), pa.lt(pb).bits(), "{a:?} < {b:?}");
            assert_eq!(sa.le(sb).bits(), pa.le(pb).bits(), "{a:?} <= {b:?}");
            assert_eq!(sa.eq(sb).bits(), pa.eq(pb).bits(), "{a:?} == {b:?}");
            let (sm, pm) = (sa.lt(sb).and(sb.le(sc)), pa.lt(pb).and(pb.le(pc)));
            assert_eq!(sm.bits(), pm.bits());
            assert!(same(
                sse2::F4::select(sm, sa, sc).to_array(),
                scalar::F4::select(pm, pa, pc).to_array()
            ));
            assert_eq!(sa.hmin().to_bits(), pa.hmin().to_bits(), "hmin {a:?}");
            assert_eq!(sse2::F4::splat(a[0]).to_array(), scalar::F4::splat(a[0]).to_array());
            assert!(same(sa.to_array(), a));
        }
    }

    #[test]
    fn hmin_and_bits_pick_lanes() {
        let v = sse2::F4::from_array([3.0, -1.0, 7.0, 2.0]);
        assert_eq!(v.hmin(), -1.0);
        assert_eq!(v.lt(sse2::F4::splat(2.5)).bits(), 0b1010);
        assert_eq!(v.eq(sse2::F4::splat(7.0)).bits(), 0b0100);
    }
}
