//! Every helper of `simd` checked lane by lane against its scalar form, over ±0, ±inf, NaN (with
//! payloads), `f32::MAX`, `f32::MIN_POSITIVE`, subnormals and deterministic random values.

use wavetrace::real::Real;
use wavetrace::simd::*;

use crate::common::Rng;
use glam::Vec3A;
use std::hint::black_box;

// ----- test inputs -------------------------------------------------------------------------------

/// A value of a random kind: raw bits (any class, NaN payloads included), a special value, a
/// value of ordinary size, or one of a random magnitude between 2⁻¹⁴⁹ and 2¹²⁷.
fn any_f32(rng: &mut Rng) -> f32 {
    match rng.next_u32() % 4 {
        0 => f32::from_bits(rng.next_u32()),
        1 => SPECIALS[rng.next_u32() as usize % SPECIALS.len()],
        2 => rng.range(-100.0, 100.0),
        _ => {
            let m = 1.0 + rng.unit();
            let e = (rng.next_u32() % 276) as i32 - 149;
            let v = m * 2f32.powi(e);
            if rng.next_u32() & 1 == 0 { v } else { -v }
        }
    }
}

/// A normal (not subnormal, zero, inf or NaN) value of either sign with `|x| < 2^limit_exp`.
fn normal_f32(rng: &mut Rng, limit_exp: i32) -> f32 {
    loop {
        let m = 1.0 + rng.unit();
        let e = (rng.next_u32() % (126 + limit_exp as u32)) as i32 - 126;
        let v = m * 2f32.powi(e);
        if v.is_normal() && v.abs() < 2f32.powi(limit_exp) {
            return if rng.next_u32() & 1 == 0 { v } else { -v };
        }
    }
}

const QNAN_PAYLOAD: u32 = 0x7FC0_1234;
const NEG_QNAN_PAYLOAD: u32 = 0xFFC5_4321;
const SNAN: u32 = 0x7F80_0001;

/// The values every helper must handle.
const SPECIALS: [f32; 24] = [
    0.0,
    -0.0,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NAN,
    f32::from_bits(QNAN_PAYLOAD),
    f32::from_bits(NEG_QNAN_PAYLOAD),
    f32::from_bits(SNAN),
    f32::MAX,
    f32::MIN,
    f32::MIN_POSITIVE,
    -f32::MIN_POSITIVE,
    f32::from_bits(1),           // smallest subnormal
    -f32::from_bits(1),          // its negative
    f32::from_bits(0x007F_FFFF), // largest subnormal
    -f32::from_bits(0x007F_FFFF),
    f32::from_bits(0x0040_0000), // MIN_POSITIVE / 2
    1.0,
    -1.0,
    0.5,
    f32::EPSILON,
    3.0,
    -7.25,
    1.0e30,
];

/// All specials, then `n` random values.
fn samples(seed: u64, n: usize) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    let mut v = SPECIALS.to_vec();
    v.extend((0..n).map(|_| any_f32(&mut rng)));
    v
}

/// Every special against every special (both orders), then `n` random pairs.
fn pairs(seed: u64, n: usize) -> Vec<(f32, f32)> {
    let mut rng = Rng::new(seed);
    let mut v = Vec::new();
    for &a in &SPECIALS {
        for &b in &SPECIALS {
            v.push((a, b));
        }
    }
    v.extend((0..n).map(|_| (any_f32(&mut rng), any_f32(&mut rng))));
    v
}

/// `xs` cut into 8-lane arrays; the last one is padded by wrapping around to the start.
fn chunks8<T: Copy>(xs: &[T]) -> Vec<[T; LANES]> {
    (0..xs.len().div_ceil(LANES))
        .map(|c| std::array::from_fn(|i| xs[(c * LANES + i) % xs.len()]))
        .collect()
}

/// Equality for results of arithmetic: the same bits, or both NaN (Rust leaves the payload of a
/// NaN produced by arithmetic unspecified, and constant folding may pick another one).
fn same_value(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn fmt(x: f32) -> String {
    format!("{x:e} (0x{:08x})", x.to_bits())
}

/// Checks an 8-wide unary op lane by lane against its scalar form with `same_value`.
fn check_unary(name: &str, inputs: &[f32], f8: impl Fn(F8) -> F8, f1: impl Fn(f32) -> f32) {
    for a in chunks8(inputs) {
        let got = to_array(f8(black_box(from_array(a))));
        for lane in 0..LANES {
            let want = f1(black_box(a[lane]));
            assert!(
                same_value(got[lane], want),
                "{name}: lane {lane}, x = {}: 8-wide {} vs scalar {}",
                fmt(a[lane]),
                fmt(got[lane]),
                fmt(want)
            );
        }
    }
}

/// Checks an 8-wide binary op lane by lane against its scalar form with `eq`.
fn check_binary(
    name: &str,
    inputs: &[(f32, f32)],
    f8: impl Fn(F8, F8) -> F8,
    f1: impl Fn(f32, f32) -> f32,
    eq: impl Fn(f32, f32, f32, f32) -> bool,
) {
    for p in chunks8(inputs) {
        let a = p.map(|x| x.0);
        let b = p.map(|x| x.1);
        let got = to_array(f8(black_box(from_array(a)), black_box(from_array(b))));
        for lane in 0..LANES {
            let want = f1(black_box(a[lane]), black_box(b[lane]));
            assert!(
                eq(a[lane], b[lane], got[lane], want),
                "{name}: lane {lane}, a = {}, b = {}: 8-wide {} vs scalar {}",
                fmt(a[lane]),
                fmt(b[lane]),
                fmt(got[lane]),
                fmt(want)
            );
        }
    }
}

/// Every lane of a mask must be all ones or all zeros.
fn assert_canonical_mask(name: &str, m: Mask8) {
    for (lane, x) in to_array(m).iter().enumerate() {
        let bits = x.to_bits();
        assert!(
            bits == 0 || bits == u32::MAX,
            "{name}: lane {lane} of a mask is 0x{bits:08x}, neither all ones nor all zeros"
        );
    }
}

// ----- masks -------------------------------------------------------------------------------------

#[test]
fn mask_from_bits_roundtrips_all_256_masks() {
    for bits in 0..256u32 {
        let m = mask_from_bits(bits);
        assert_canonical_mask("mask_from_bits", m);
        assert_eq!(
            mask_bits(m),
            bits,
            "mask_bits(mask_from_bits({bits:#010b}))"
        );
        for lane in 0..LANES {
            let set = to_array(m)[lane].to_bits() == u32::MAX;
            assert_eq!(
                set,
                bits & (1 << lane) != 0,
                "bits {bits:#010b}, lane {lane}"
            );
        }
        assert_eq!(any(m), bits != 0, "any({bits:#010b})");
        assert_eq!(none(m), bits == 0, "none({bits:#010b})");
        // Bits above the eighth name no lane and are ignored.
        assert_eq!(mask_bits(mask_from_bits(bits | 0xFFFF_FF00)), bits);
    }
}

#[test]
fn mask_all_and_mask_none_are_canonical() {
    assert_canonical_mask("mask_all", mask_all());
    assert_canonical_mask("mask_none", mask_none());
    assert_eq!(mask_bits(mask_all()), 0xFF);
    assert_eq!(mask_bits(mask_none()), 0);
    assert!(any(mask_all()) && !none(mask_all()));
    assert!(!any(mask_none()) && none(mask_none()));
    for x in to_array(mask_none()) {
        assert_eq!(x.to_bits(), 0, "mask_none holds +0.0 bits");
    }
}

#[test]
fn mask_and_or_and_not_match_bit_operations() {
    for a in 0..256u32 {
        let ma = mask_from_bits(a);
        for b in 0..256u32 {
            let mb = mask_from_bits(b);
            let (m_and, m_or, m_andn) = (and(ma, mb), or(ma, mb), and_not(ma, mb));
            assert_eq!(mask_bits(m_and), a & b, "and({a:#010b}, {b:#010b})");
            assert_eq!(mask_bits(m_or), a | b, "or({a:#010b}, {b:#010b})");
            assert_eq!(
                mask_bits(m_andn),
                a & !b & 0xFF,
                "and_not({a:#010b}, {b:#010b})"
            );
            assert_canonical_mask("and", m_and);
            assert_canonical_mask("or", m_or);
            assert_canonical_mask("and_not", m_andn);
        }
    }
}

#[test]
fn comparisons_match_scalar_and_nan_compares_false() {
    let ps = pairs(11, 4000);
    type Cmp = (&'static str, fn(F8, F8) -> Mask8, fn(f32, f32) -> bool);
    let cmps: [Cmp; 4] = [
        ("lt", lt, |a, b| a < b),
        ("le", le, |a, b| a <= b),
        ("gt", gt, |a, b| a > b),
        ("ge", ge, |a, b| a >= b),
    ];
    for (name, f8, f1) in cmps {
        for p in chunks8(&ps) {
            let a = p.map(|x| x.0);
            let b = p.map(|x| x.1);
            let m = f8(black_box(from_array(a)), black_box(from_array(b)));
            assert_canonical_mask(name, m);
            let bits = mask_bits(m);
            for lane in 0..LANES {
                let want = f1(black_box(a[lane]), black_box(b[lane]));
                assert_eq!(
                    bits & (1 << lane) != 0,
                    want,
                    "{name}: lane {lane}, a = {}, b = {}",
                    fmt(a[lane]),
                    fmt(b[lane])
                );
                if a[lane].is_nan() || b[lane].is_nan() {
                    assert!(!want, "{name} with a NaN operand must be false");
                }
            }
        }
    }
}

// ----- select ------------------------------------------------------------------------------------

/// `lookup8` must give every lane `table[idx % 8]` with its bits intact (NaN payloads, -0), for
/// every index 0..8 in every lane and for indices past 8 (which a caller may hold in lanes it
/// ignores: the permute reads their low three bits, never memory).
#[test]
fn lookup8_reads_the_table_lane_of_each_index() {
    let mut rng = Rng::new(0x1007_c8e8);
    for _ in 0..2000 {
        let t: [f32; LANES] = std::array::from_fn(|_| any_f32(&mut rng));
        let idx: [u32; LANES] = std::array::from_fn(|_| match rng.next_u32() % 4 {
            0 => rng.next_u32(),
            _ => rng.next_u32() % 8,
        });
        let got = to_array(lookup8(from_array(t), U8::from(idx)));
        for lane in 0..LANES {
            let want = t[idx[lane] as usize % LANES];
            assert_eq!(
                got[lane].to_bits(),
                want.to_bits(),
                "lane {lane}, index {}",
                idx[lane]
            );
        }
    }
}

#[test]
fn select_matches_scalar_and_keeps_unselected_bits() {
    let mut rng = Rng::new(3);
    let values = samples(4, 2000);
    for round in 0..2000 {
        let bits = if round < 256 {
            round as u32
        } else {
            rng.next_u32() & 0xFF
        };
        let a: [f32; LANES] =
            std::array::from_fn(|_| values[rng.next_u32() as usize % values.len()]);
        // `b` is what unselected lanes keep: NaN payloads, signalling NaNs and -0 among them.
        let b: [f32; LANES] = std::array::from_fn(|i| match (round + i) % 4 {
            0 => f32::from_bits(QNAN_PAYLOAD ^ i as u32),
            1 => f32::from_bits(SNAN + i as u32),
            2 => -0.0,
            _ => f32::from_bits(rng.next_u32()),
        });
        let got = to_array(select(
            black_box(mask_from_bits(bits)),
            black_box(from_array(a)),
            black_box(from_array(b)),
        ));
        for lane in 0..LANES {
            let want = if bits & (1 << lane) != 0 {
                a[lane]
            } else {
                b[lane]
            };
            assert_eq!(
                got[lane].to_bits(),
                want.to_bits(),
                "select: mask {bits:#010b}, lane {lane}, a = {}, b = {}, got {}",
                fmt(a[lane]),
                fmt(b[lane]),
                fmt(got[lane])
            );
        }
    }
}

#[test]
fn select_u_matches_scalar_and_keeps_unselected_bits() {
    let mut rng = Rng::new(5);
    for round in 0..2000u32 {
        let bits = if round < 256 {
            round
        } else {
            rng.next_u32() & 0xFF
        };
        let a: [u32; LANES] = std::array::from_fn(|_| rng.next_u32());
        let b: [u32; LANES] = std::array::from_fn(|i| match i % 3 {
            0 => u32::MAX,
            1 => 0,
            _ => rng.next_u32(),
        });
        let got = u_to_array(select_u(
            black_box(mask_from_bits(bits)),
            black_box(u_from_array(a)),
            black_box(u_from_array(b)),
        ));
        for lane in 0..LANES {
            let want = if bits & (1 << lane) != 0 {
                a[lane]
            } else {
                b[lane]
            };
            assert_eq!(got[lane], want, "select_u: mask {bits:#010b}, lane {lane}");
        }
    }
}

#[test]
fn splat_and_array_conversions_keep_bits() {
    for x in samples(6, 64) {
        for y in to_array(splat(x)) {
            assert_eq!(y.to_bits(), x.to_bits(), "splat({})", fmt(x));
        }
    }
    for a in chunks8(&samples(7, 200)) {
        let back = to_array(from_array(a));
        assert_eq!(back.map(f32::to_bits), a.map(f32::to_bits));
    }
    let mut rng = Rng::new(8);
    let u: [u32; LANES] = std::array::from_fn(|_| rng.next_u32());
    assert_eq!(u_to_array(u_from_array(u)), u);
    assert_eq!(u_to_array(u_splat(0xDEAD_BEEF)), [0xDEAD_BEEF; LANES]);
}

#[test]
fn gather_reads_masked_lanes_and_zeroes_the_rest() {
    let values: Vec<f32> = (0..40).map(|i| i as f32 * 1.5 - 7.0).collect();
    let mut rng = Rng::new(9);
    for bits in 0..256u32 {
        let idx: [u32; LANES] = std::array::from_fn(|_| rng.next_u32() % 40);
        let got = to_array(gather(&values, idx, bits));
        for lane in 0..LANES {
            let want = if bits & (1 << lane) != 0 {
                values[idx[lane] as usize]
            } else {
                0.0
            };
            assert_eq!(got[lane].to_bits(), want.to_bits(), "gather lane {lane}");
        }
    }
}

// ----- arithmetic --------------------------------------------------------------------------------

#[test]
fn sqrt_is_bit_identical_to_f32_sqrt() {
    let mut inputs = samples(12, 20_000);
    // Perfect squares and their neighbours, where a wrong rounding would show.
    for i in 1..2000u32 {
        let sq = (i * i) as f32;
        inputs.extend([
            sq,
            f32::from_bits(sq.to_bits() + 1),
            f32::from_bits(sq.to_bits() - 1),
        ]);
    }
    check_unary("sqrt", &inputs, sqrt, f32::sqrt);
}

/// `f32::min`/`max` may return either zero when the operands are +0 and -0 (IEEE minNum leaves it
/// open); every other result, NaN rules included, must match bit for bit.
fn min_max_agree(a: f32, b: f32, got: f32, want: f32) -> bool {
    if a == 0.0 && b == 0.0 {
        return got == 0.0 && (got.to_bits() == a.to_bits() || got.to_bits() == b.to_bits());
    }
    if a.is_nan() && b.is_nan() {
        return got.is_nan();
    }
    got.to_bits() == want.to_bits()
}

#[test]
fn min_max_match_f32_min_max_including_nan() {
    let ps = pairs(13, 20_000);
    check_binary("min", &ps, min, f32::min, min_max_agree);
    check_binary("max", &ps, max, f32::max, min_max_agree);
    // The NaN rule itself, stated without the oracle: a NaN operand yields the other one.
    for &x in &SPECIALS {
        if x.is_nan() {
            continue;
        }
        for nan in [f32::NAN, f32::from_bits(NEG_QNAN_PAYLOAD)] {
            for (a, b) in [(nan, x), (x, nan)] {
                let lo = to_array(min(splat(a), splat(b)))[0];
                let hi = to_array(max(splat(a), splat(b)))[0];
                assert_eq!(lo.to_bits(), x.to_bits(), "min({}, {})", fmt(a), fmt(b));
                assert_eq!(hi.to_bits(), x.to_bits(), "max({}, {})", fmt(a), fmt(b));
            }
        }
    }
}

#[test]
fn fast_min_max_match_min_max_without_nan() {
    let ps: Vec<(f32, f32)> = pairs(14, 20_000)
        .into_iter()
        .filter(|(a, b)| !a.is_nan() && !b.is_nan())
        .collect();
    check_binary("fast_min", &ps, fast_min, f32::min, min_max_agree);
    check_binary("fast_max", &ps, fast_max, f32::max, min_max_agree);
}

#[test]
fn safe_rcp_is_bit_identical_to_safe_rcp1() {
    let mut inputs = samples(15, 20_000);
    // The threshold and its neighbours.
    let m = SAFE_RCP_MIN.to_bits();
    for b in [m - 2, m - 1, m, m + 1, m + 2] {
        inputs.extend([f32::from_bits(b), -f32::from_bits(b)]);
    }
    check_unary("safe_rcp", &inputs, safe_rcp, safe_rcp1);
}

#[test]
fn safe_rcp_is_finite_and_signed_for_finite_or_zero_input() {
    let mut inputs = samples(16, 20_000);
    inputs.retain(|x| x.is_finite());
    for a in chunks8(&inputs) {
        let got = to_array(safe_rcp(from_array(a)));
        for lane in 0..LANES {
            let (x, r) = (a[lane], got[lane]);
            assert!(
                r.is_finite(),
                "safe_rcp({}) = {} is not finite",
                fmt(x),
                fmt(r)
            );
            assert_eq!(
                r.is_sign_negative(),
                x.is_sign_negative(),
                "safe_rcp({}) = {} has the wrong sign",
                fmt(x),
                fmt(r)
            );
            if x.abs() < SAFE_RCP_MIN {
                // Zero and subnormals (-0 included) become ±1/MIN_POSITIVE = ±2^126.
                assert_eq!(r, 2f32.powi(126).copysign(x), "safe_rcp({})", fmt(x));
            }
        }
    }
    assert_eq!(
        safe_rcp1(-0.0),
        -(2f32.powi(126)),
        "-0 must map to a negative reciprocal"
    );
    assert_eq!(safe_rcp1(0.0), 2f32.powi(126));
    // Infinite input gives a zero of the same sign, still no NaN.
    assert_eq!(safe_rcp1(f32::INFINITY).to_bits(), 0.0f32.to_bits());
    assert_eq!(safe_rcp1(f32::NEG_INFINITY).to_bits(), (-0.0f32).to_bits());
}

#[test]
fn safe_divisor1_leaves_normal_values_alone() {
    let mut rng = Rng::new(17);
    for _ in 0..10_000 {
        let x = normal_f32(&mut rng, 128);
        assert_eq!(safe_divisor1(x).to_bits(), x.to_bits(), "{}", fmt(x));
    }
}

/// Relative error of `approx` against the f64 value `exact`.
fn rel_err(approx: f32, exact: f64) -> f64 {
    ((approx as f64 - exact) / exact).abs()
}

/// The hardware estimates' documented bound (Intel SDM: `|rel err| <= 1.5·2⁻¹²`).
const ESTIMATE_REL_ERR: f64 = 1.5 / 4096.0;
/// One Newton step squares the estimate's error (about 2⁻²³) and adds a few f32 roundings.
const NEWTON_REL_ERR: f64 = 1.0 / 2_097_152.0; // 2^-21

/// Normal inputs whose reciprocal is normal too (`vrcpps` flushes subnormal results to zero).
fn rcp_inputs(seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    let mut v = vec![
        1.0,
        -1.0,
        3.0,
        SAFE_RCP_MIN,
        -SAFE_RCP_MIN,
        2f32.powi(125),
        0.1,
    ];
    v.extend((0..40_000).map(|_| normal_f32(&mut rng, 126)));
    v.extend((0..10_000).map(|_| rng.range(0.5, 2.0)));
    v
}

fn check_rcp_bound(name: &str, f8: fn(F8) -> F8, bound: f64) {
    let mut worst = 0.0f64;
    for a in chunks8(&rcp_inputs(18)) {
        let got = to_array(f8(from_array(a)));
        for lane in 0..LANES {
            let exact = 1.0 / a[lane] as f64;
            let e = rel_err(got[lane], exact);
            worst = worst.max(e);
            assert!(
                e < bound,
                "{name}({}) = {}: relative error {e:e} >= {bound:e}",
                fmt(a[lane]),
                fmt(got[lane])
            );
        }
    }
    assert!(
        worst > 0.0,
        "{name}: no error at all, is it really an estimate?"
    );
}

#[test]
fn safe_rcp_estimate_is_within_its_bound() {
    check_rcp_bound("safe_rcp_estimate", safe_rcp_estimate, ESTIMATE_REL_ERR);
}

#[test]
fn safe_rcp_newton_is_within_its_bound() {
    check_rcp_bound("safe_rcp_newton", safe_rcp_newton, NEWTON_REL_ERR);
}

#[test]
fn safe_rcp_estimates_are_finite_and_signed_for_zero_and_subnormal_input() {
    let tiny = [
        0.0,
        -0.0,
        f32::from_bits(1),
        -f32::from_bits(1),
        f32::from_bits(0x007F_FFFF),
    ];
    for f8 in [safe_rcp_estimate, safe_rcp_newton] {
        for &x in &tiny {
            let r = to_array(f8(splat(x)))[0];
            assert!(
                r.is_finite(),
                "estimate of 1/{} = {} is not finite",
                fmt(x),
                fmt(r)
            );
            assert_eq!(
                r.is_sign_negative(),
                x.is_sign_negative(),
                "sign of 1/{}",
                fmt(x)
            );
            assert!(rel_err(r, 2f64.powi(126).copysign(x as f64)) < ESTIMATE_REL_ERR);
        }
    }
}

fn check_rsqrt_bound(name: &str, f8: fn(F8) -> F8, bound: f64) {
    let mut rng = Rng::new(19);
    let mut inputs = vec![
        1.0,
        4.0,
        2.0,
        f32::MIN_POSITIVE,
        f32::MAX,
        0.25,
        1.0e-30,
        1.0e30,
    ];
    inputs.extend((0..40_000).map(|_| normal_f32(&mut rng, 128).abs()));
    inputs.extend((0..10_000).map(|_| rng.range(0.5, 4.0)));
    let mut worst = 0.0f64;
    for a in chunks8(&inputs) {
        let got = to_array(f8(from_array(a)));
        for lane in 0..LANES {
            let exact = 1.0 / (a[lane] as f64).sqrt();
            let e = rel_err(got[lane], exact);
            worst = worst.max(e);
            assert!(
                e < bound,
                "{name}({}) = {}: relative error {e:e} >= {bound:e}",
                fmt(a[lane]),
                fmt(got[lane])
            );
        }
    }
    assert!(
        worst > 0.0,
        "{name}: no error at all, is it really an estimate?"
    );
}

#[test]
fn rsqrt_estimate_is_within_its_bound() {
    check_rsqrt_bound("rsqrt_estimate", rsqrt_estimate, ESTIMATE_REL_ERR);
}

#[test]
fn rsqrt_newton_is_within_its_bound() {
    check_rsqrt_bound("rsqrt_newton", rsqrt_newton, NEWTON_REL_ERR);
}

#[test]
fn rsqrt_estimate_special_values() {
    let r = |x: f32| to_array(rsqrt_estimate(splat(x)))[0];
    assert_eq!(r(0.0), f32::INFINITY);
    assert_eq!(r(f32::INFINITY).to_bits(), 0.0f32.to_bits());
    assert!(r(-1.0).is_nan(), "rsqrt of a negative number is NaN");
    assert!(r(f32::NAN).is_nan());
}

// ----- Vec3x8 ------------------------------------------------------------------------------------

/// A random vector: mostly ordinary components, sometimes a special one.
fn rand_vec(rng: &mut Rng) -> [f32; 3] {
    std::array::from_fn(|_| match rng.next_u32() % 8 {
        0 => any_f32(rng),
        1 => SPECIALS[rng.next_u32() as usize % SPECIALS.len()],
        2 => rng.range(-1.0e4, 1.0e4),
        3 => rng.range(-1.0e-3, 1.0e-3),
        _ => rng.range(-10.0, 10.0),
    })
}

fn rand_packet(rng: &mut Rng) -> ([[f32; 3]; LANES], Vec3x8) {
    let v: [[f32; 3]; LANES] = std::array::from_fn(|_| rand_vec(rng));
    (v, Vec3x8::from_lanes(v))
}

fn va(v: [f32; 3]) -> Vec3A {
    Vec3A::new(v[0], v[1], v[2])
}

fn arr(v: Vec3A) -> [f32; 3] {
    [v.x, v.y, v.z]
}

fn fmt3(v: [f32; 3]) -> String {
    format!("[{}, {}, {}]", fmt(v[0]), fmt(v[1]), fmt(v[2]))
}

fn assert_same3(name: &str, lane: usize, inputs: &str, got: [f32; 3], want: [f32; 3]) {
    assert!(
        (0..3).all(|k| same_value(got[k], want[k])),
        "{name}: lane {lane}, {inputs}: 8-wide {} vs scalar {}",
        fmt3(got),
        fmt3(want)
    );
}

const VEC_ROUNDS: usize = 5000;

#[test]
fn vec3x8_lane_layout_keeps_bits() {
    let mut rng = Rng::new(20);
    for _ in 0..500 {
        let (v, p) = rand_packet(&mut rng);
        for lane in 0..LANES {
            assert_eq!(p.lane(lane).map(f32::to_bits), v[lane].map(f32::to_bits));
            assert_eq!(to_array(p.x)[lane].to_bits(), v[lane][0].to_bits());
            assert_eq!(to_array(p.y)[lane].to_bits(), v[lane][1].to_bits());
            assert_eq!(to_array(p.z)[lane].to_bits(), v[lane][2].to_bits());
        }
        // set_lane changes exactly one lane, bit for bit.
        let mut q = p;
        let lane = rng.next_u32() as usize % LANES;
        let w = [f32::from_bits(QNAN_PAYLOAD), -0.0, f32::from_bits(SNAN)];
        q.set_lane(lane, w);
        for i in 0..LANES {
            let want = if i == lane { w } else { v[i] };
            assert_eq!(
                q.lane(i).map(f32::to_bits),
                want.map(f32::to_bits),
                "set_lane({lane})"
            );
        }
        let s = rand_vec(&mut rng);
        let sp = Vec3x8::splat(s);
        for i in 0..LANES {
            assert_eq!(
                sp.lane(i).map(f32::to_bits),
                s.map(f32::to_bits),
                "splat lane {i}"
            );
        }
    }
}

#[test]
fn vec3x8_dot_cross_normalize_match_real_forms() {
    let mut rng = Rng::new(21);
    for _ in 0..VEC_ROUNDS {
        let (a, pa) = rand_packet(&mut rng);
        let (b, pb) = rand_packet(&mut rng);
        let dot = to_array(black_box(pa).dot(black_box(pb)));
        let cross = pa.cross(pb);
        let norm = pa.normalize();
        for lane in 0..LANES {
            let inputs = format!("a = {}, b = {}", fmt3(a[lane]), fmt3(b[lane]));
            let want = <f32 as Real>::dot(va(a[lane]), va(b[lane]));
            assert!(
                same_value(dot[lane], want),
                "dot: lane {lane}, {inputs}: 8-wide {} vs scalar {}",
                fmt(dot[lane]),
                fmt(want)
            );
            let want = arr(<f32 as Real>::cross(va(a[lane]), va(b[lane])));
            assert_same3("cross", lane, &inputs, cross.lane(lane), want);
            let want = arr(<f32 as Real>::normalize(va(a[lane])));
            assert_same3("normalize", lane, &inputs, norm.lane(lane), want);
        }
    }
}

#[test]
fn vec3x8_arithmetic_matches_scalar() {
    let mut rng = Rng::new(22);
    for _ in 0..VEC_ROUNDS {
        let (a, pa) = rand_packet(&mut rng);
        let (b, pb) = rand_packet(&mut rng);
        let s: [f32; LANES] = std::array::from_fn(|_| rand_vec(&mut rng)[0]);
        let ps = from_array(s);
        let (pa, pb) = (black_box(pa), black_box(pb));
        type Scalar = fn(Vec3A, Vec3A, f32) -> Vec3A;
        let ops: [(&str, Vec3x8, Scalar); 7] = [
            ("mul_v", pa.mul_v(pb), |a, b, _| a * b),
            ("div_s", pa.div_s(ps), |a, _, s| {
                Vec3A::new(a.x / s, a.y / s, a.z / s)
            }),
            ("add", pa + pb, |a, b, _| a + b),
            ("sub", pa - pb, |a, b, _| a - b),
            ("neg", -pa, |a, _, _| -a),
            ("mul", pa * ps, |a, _, s| a * s),
            (
                "normal8-like (a - b) / s",
                (pa - pb).div_s(ps),
                |a, b, s| {
                    let v = a - b;
                    Vec3A::new(v.x / s, v.y / s, v.z / s)
                },
            ),
        ];
        for (name, got, f1) in ops {
            for lane in 0..LANES {
                let inputs = format!(
                    "a = {}, b = {}, s = {}",
                    fmt3(a[lane]),
                    fmt3(b[lane]),
                    fmt(s[lane])
                );
                let want = arr(f1(va(a[lane]), va(b[lane]), s[lane]));
                assert_same3(name, lane, &inputs, got.lane(lane), want);
            }
        }
    }
}

#[test]
fn vec3x8_select_keeps_bits_of_both_sides() {
    let mut rng = Rng::new(23);
    for bits in 0..256u32 {
        let (a, pa) = rand_packet(&mut rng);
        let (b, pb) = rand_packet(&mut rng);
        let got = Vec3x8::select(mask_from_bits(bits), pa, pb);
        for lane in 0..LANES {
            let want = if bits & (1 << lane) != 0 {
                a[lane]
            } else {
                b[lane]
            };
            assert_eq!(
                got.lane(lane).map(f32::to_bits),
                want.map(f32::to_bits),
                "Vec3x8::select: mask {bits:#010b}, lane {lane}"
            );
        }
    }
}

#[test]
fn vec3x8_normalize_approx_is_within_its_bound() {
    let mut rng = Rng::new(24);
    for _ in 0..VEC_ROUNDS {
        let v: [[f32; 3]; LANES] =
            std::array::from_fn(|_| std::array::from_fn(|_| rng.range(-100.0, 100.0)));
        let p = Vec3x8::from_lanes(v);
        // Per component: the rsqrt bound plus the roundings of `v·v` and of the final product.
        for (newton, bound) in [
            (false, ESTIMATE_REL_ERR + 1e-6),
            (true, NEWTON_REL_ERR + 1e-6),
        ] {
            let got = p.normalize_approx(newton);
            for lane in 0..LANES {
                let x = v[lane].map(|c| c as f64);
                let len = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                for k in 0..3 {
                    let exact = x[k] / len;
                    let err = (got.lane(lane)[k] as f64 - exact).abs();
                    assert!(
                        err <= bound * exact.abs(),
                        "normalize_approx(newton = {newton}): lane {lane}, v = {}, component {k}: \
                         {} vs {exact:e}",
                        fmt3(v[lane]),
                        fmt(got.lane(lane)[k])
                    );
                }
            }
        }
    }
}

// ----- lane compaction ---------------------------------------------------------------------------

#[test]
fn for_each_lane_visits_set_lanes_lowest_first() {
    for bits in 0..256u32 {
        let mut seen = Vec::new();
        for_each_lane(bits, |lane| seen.push(lane));
        let want: Vec<usize> = (0..LANES).filter(|&l| bits & (1 << l) != 0).collect();
        assert_eq!(seen, want, "for_each_lane({bits:#010b})");
    }
}

#[test]
fn compact_into_appends_selected_lanes_in_order() {
    let mut rng = Rng::new(25);
    for bits in 0..256u32 {
        let v: [f32; LANES] = std::array::from_fn(|i| match i % 3 {
            0 => f32::from_bits(QNAN_PAYLOAD + i as u32),
            1 => -0.0,
            _ => any_f32(&mut rng),
        });
        let prefix: Vec<f32> = (0..(bits % 5)).map(|_| any_f32(&mut rng)).collect();
        let mut out = prefix.clone();
        let n = compact_into(from_array(v), bits, &mut out);
        assert_eq!(
            n,
            bits.count_ones() as usize,
            "compact_into({bits:#010b}) count"
        );
        assert_eq!(out.len(), prefix.len() + n);
        let want: Vec<u32> = prefix
            .iter()
            .copied()
            .chain((0..LANES).filter(|&l| bits & (1 << l) != 0).map(|l| v[l]))
            .map(f32::to_bits)
            .collect();
        let got: Vec<u32> = out.iter().map(|x| x.to_bits()).collect();
        assert_eq!(got, want, "compact_into({bits:#010b})");
    }
}

#[test]
fn load_packet_full_tail_and_past_end() {
    let fill = f32::from_bits(QNAN_PAYLOAD);
    for len in 0..=20usize {
        let src: Vec<f32> = (0..len).map(|i| i as f32 + 0.25).collect();
        for start in 0..=len + 9 {
            let (v, m) = load_packet(&src, start, fill);
            let n = len.saturating_sub(start).min(LANES);
            assert_canonical_mask("load_packet", m);
            assert_eq!(
                mask_bits(m),
                (1u32 << n) - 1,
                "load_packet(len {len}, start {start}) mask"
            );
            let a = to_array(v);
            for lane in 0..LANES {
                let want = if lane < n { src[start + lane] } else { fill };
                assert_eq!(
                    a[lane].to_bits(),
                    want.to_bits(),
                    "load_packet(len {len}, start {start}) lane {lane}"
                );
            }
        }
    }
}

// ----- integer-ULP offsets -------------------------------------------------------------------------

#[test]
fn norm2_minus_sq_is_bit_identical_to_the_scalar_and_correctly_rounded() {
    // Special values in every position (NaN, ±inf, MAX overflowing to inf, subnormals) and random
    // ones; then the case it exists for: |v| ≈ r at 1e4, where f32 `v·v − r²` loses the answer.
    let xs = samples(31, 8 * 400);
    for c in chunks8(&xs).chunks(4) {
        let [x, y, z, r] = [c[0], c[1 % c.len()], c[2 % c.len()], c[3 % c.len()]];
        let v = Vec3x8::new(F8::new(x), F8::new(y), F8::new(z));
        let got = norm2_minus_sq(v, F8::new(r)).to_array();
        for i in 0..LANES {
            let want = f32::norm2_minus_sq(Vec3A::new(x[i], y[i], z[i]), r[i]);
            assert!(
                same_value(got[i], want),
                "lane {i}: ({}, {}, {}), r {}: {} vs {}",
                fmt(x[i]),
                fmt(y[i]),
                fmt(z[i]),
                fmt(r[i]),
                fmt(got[i]),
                fmt(want)
            );
        }
    }
    let v = Vec3x8::splat([0.0, 10001.0, 0.0]);
    assert_eq!(norm2_minus_sq(v, splat(1e4)).to_array()[0], 20001.0);
    let naive = black_box(10001.0f32) * 10001.0 - 1e4 * 1e4;
    assert_eq!(naive, 20000.0, "the cancellation it guards against");
}

#[test]
fn compact_into_u_appends_selected_lanes_in_order() {
    let mut rng = Rng::new(26);
    for bits in 0..512u32 {
        // Bits above the eighth are not lanes and must be ignored.
        let v: [u32; LANES] = std::array::from_fn(|_| rng.next_u32());
        let prefix: Vec<u32> = (0..(bits % 3)).map(|_| rng.next_u32()).collect();
        let mut out = prefix.clone();
        let n = compact_into_u(U8::from(v), bits, &mut out);
        let want: Vec<u32> = prefix
            .iter()
            .copied()
            .chain((0..LANES).filter(|&l| bits & (1 << l) != 0).map(|l| v[l]))
            .collect();
        assert_eq!(
            n,
            (bits & 0xff).count_ones() as usize,
            "count for {bits:#011b}"
        );
        assert_eq!(out, want, "compact_into_u({bits:#011b})");
    }
}

/// `load_rows8`/`load_rows4`/`load_half_rows8` transpose the rows (or half rows) the lanes
/// name, clamping past-the-end indices to the last row, exactly as a per-word
/// `gather8_u`/`gather8` of the same rows does.
#[test]
fn load_rows_transposes_the_named_rows() {
    let mut rng = Rng::new(27);
    for len in [1usize, 2, 7, 64] {
        let rows8: Vec<[u32; 8]> = (0..len)
            .map(|_| std::array::from_fn(|_| rng.next_u32()))
            .collect();
        let rows4: Vec<[f32; 4]> = (0..len)
            .map(|_| std::array::from_fn(|_| any_f32(&mut rng)))
            .collect();
        for _ in 0..50 {
            let idx: [u32; LANES] = std::array::from_fn(|_| match rng.next_u32() % 4 {
                0 => u32::MAX - rng.next_u32() % 3,
                1 => len as u32 + rng.next_u32() % 5,
                _ => rng.next_u32() % len as u32,
            });
            let clamp = |i: u32| (i as usize).min(len - 1);
            let got8 = load_rows8(&rows8, U8::from(idx));
            let got4 = load_rows4(&rows4, U8::from(idx));
            let halves = [
                load_half_rows8::<0>(&rows8, U8::from(idx)),
                load_half_rows8::<1>(&rows8, U8::from(idx)),
            ];
            for lane in 0..LANES {
                let r = clamp(idx[lane]);
                for (h, half) in halves.iter().enumerate() {
                    for k in 0..4 {
                        assert_eq!(
                            half[k].to_array()[lane],
                            rows8[r][4 * h + k],
                            "half row {h} word {k} lane {lane}"
                        );
                    }
                }
                for k in 0..8 {
                    assert_eq!(
                        got8[k].to_array()[lane],
                        rows8[r][k],
                        "rows8 word {k} lane {lane}"
                    );
                }
                for k in 0..4 {
                    assert_eq!(
                        to_array(got4[k])[lane].to_bits(),
                        rows4[r][k].to_bits(),
                        "rows4 element {k} lane {lane}"
                    );
                }
            }
        }
    }
}

/// `f_to_u` (a plain truncation since 2026-12-21) is exact on the integers a grid cell id can
/// be (below 2²⁴), and whatever it gives for a lane outside them (a lane that left the grid
/// has index −1 or past the last cell; NaN, infinities) still reads a row in bounds: the one
/// `load_rows8`'s clamp to the last row names.
#[test]
fn f_to_u_is_exact_on_cell_ids_and_its_other_lanes_load_in_bounds() {
    let mut rng = Rng::new(41);
    for _ in 0..200 {
        let ints: [u32; LANES] = std::array::from_fn(|_| rng.next_u32() % (1 << 24));
        let got = f_to_u(F8::new(ints.map(|i| i as f32))).to_array();
        assert_eq!(got, ints);
    }
    let edges = [
        0u32,
        1,
        (1 << 23) - 1,
        1 << 23,
        (1 << 24) - 1,
        7,
        1000,
        289 * 12 * 289,
    ];
    assert_eq!(f_to_u(F8::new(edges.map(|i| i as f32))).to_array(), edges);
    let rows: Vec<[u32; 8]> = (0..5u32).map(|r| [r; 8]).collect();
    let odd = [
        -1.0,
        -0.5,
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        3.0e9,
        -3.0e9,
        1.0e30,
    ];
    let ids = f_to_u(F8::new(odd)).to_array();
    let words = load_rows8(&rows, U8::from(ids));
    for (lane, x) in odd.iter().enumerate() {
        // The value is the platform's (x86 gives 2³¹ for NaN and out-of-range lanes, −1 as
        // 2³² − 1); the row read is the one the clamp to the last row names.
        assert_eq!(
            words[0].to_array()[lane],
            ids[lane].min(4),
            "lane {lane} ({x})"
        );
    }
    // −0.5 truncates towards zero, to row 0.
    assert_eq!(ids[1], 0);
}
