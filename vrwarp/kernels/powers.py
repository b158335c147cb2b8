"""The opacity correction's power ``(1 - a)^r`` of float32 frames on the CPU, one C++ body for the generic
and the batched list pass (rendering model §4; docs/accuracy.md, "The opacity correction's power").

libm's ``powf`` and ``pow`` are calls that keep a loop over samples scalar, and a vectorized libm gives
other bits than the scalar one, so the two passes could not share it. Here ``x^y = exp(y ln x)`` is formed
in float64 from Taylor series after the usual range reductions (``x = 2^k m``, ``m`` in [sqrt(1/2),
sqrt(2)), ``ln m = 2 atanh(s)``; ``y ln x = n ln 2 + r``, ``|r| <= ln 2 / 2``), with bit operations for the
powers of two and selects for the ends: no table, no call, no branch, so clang vectorizes a loop of it.
Its relative error is a few float64 ulps (4e-15 against glibc's ``pow`` over 2e7 random arguments), so
the float32 power rounded from it is the correctly rounded one (all 2e7 cases; glibc's ``powf`` missed it
in 0.07 % of them by one ulp). CUDA keeps its own ``pow``/``powf``.
"""

import functools

import warp as wp

# C++: lambdas ``vr_exp(t)`` = e^t for t < 700 (0 below -693, where e^t < 2^-1000; a NaN stays NaN) and
# ``vr_pow(x, y)`` = x^y = vr_exp(y ln x) for x >= 0 (0 at x = 0), 0 < y, y ln x < 700.
# One statement an operation and no contraction to FMA, so every caller gets the same bits.
POW_LAMBDA = r"""
    auto vr_exp = [](double t) -> double {
#pragma clang fp contract(off)
        const double ln2_hi = 6.93147180369123816490e-01, ln2_lo = 1.90821492927058770002e-10;
        const double shifter = 6755399441055744.0;  // 1.5 * 2^52: adding it rounds to a whole number
        // exp(t) = 2^n exp(r): n = round(t / ln 2), r = t - n ln 2 (ln 2 in two parts)
        const double nn = t * 1.4426950408889634 + shifter;
        const double nd = nn - shifter;
        const double r = (t - nd * ln2_hi) - nd * ln2_lo;
        // exp(r), Taylor to r^13/13! (|r| <= 0.3466: the rest < 2^-57), in Estrin's form
        const double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
        const double e0 = 1.0 + r, e1 = 0.5 + r * (1.0 / 6.0), e2 = 1.0 / 24.0 + r * (1.0 / 120.0);
        const double e3 = 1.0 / 720.0 + r * (1.0 / 5040.0), e4 = 1.0 / 40320.0 + r * (1.0 / 362880.0);
        const double e5 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0);
        const double e6 = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0);
        const double f0 = e0 + r2 * e1, f1 = e2 + r2 * e3, f2 = e4 + r2 * e5;
        const double e = (f0 + r4 * f1) + r8 * (f2 + r4 * e6);
        // times 2^n on the exponent bits (n is the low bits of nn)
        const unsigned long long n_bits = __builtin_bit_cast(unsigned long long, nn) - 0x4338000000000000ULL;
        const double scaled = __builtin_bit_cast(double, __builtin_bit_cast(unsigned long long, e) + (n_bits << 52));
        return t > -693.0 ? scaled : (t == t ? 0.0 : t);  // 2^n stays a normal number
    };
    auto vr_pow = [vr_exp](double x, double y) -> double {
#pragma clang fp contract(off)
        const double ln2_hi = 6.93147180369123816490e-01, ln2_lo = 1.90821492927058770002e-10;
        const double shifter = 6755399441055744.0;
        const unsigned long long ix = __builtin_bit_cast(unsigned long long, x);
        // x = 2^k m, m in [sqrt(1/2), sqrt(2)): k from the exponent of x / sqrt(1/2)
        const long long k = static_cast<long long>(ix - 0x3fe6a09e667f3bcdULL) >> 52;
        const double m = __builtin_bit_cast(double, ix - (static_cast<unsigned long long>(k) << 52));
        const double f = m - 1.0;  // exact (Sterbenz)
        const double s = f / (2.0 + f);
        const double z = s * s;
        // ln m = 2 atanh(s) = 2s (1 + z/3 + z^2/5 + ...), to z^11/23 (|s| <= 0.1716: the rest < 2^-57), the
        // polynomial in Estrin's form (a short dependency chain: a loop's lanes overlap)
        const double z2 = z * z, z4 = z2 * z2, z8 = z4 * z4;
        const double a0 = 1.0 / 3.0 + z * (1.0 / 5.0), a1 = 1.0 / 7.0 + z * (1.0 / 9.0);
        const double a2 = 1.0 / 11.0 + z * (1.0 / 13.0), a3 = 1.0 / 15.0 + z * (1.0 / 17.0);
        const double a4 = 1.0 / 19.0 + z * (1.0 / 21.0);
        const double b0 = a0 + z2 * a1, b1 = a2 + z2 * a3, b2 = a4 + z2 * (1.0 / 23.0);
        const double p = (b0 + z4 * b1) + z8 * b2;
        // k as a double without an int64 conversion (none in AVX2): |k| < 2^51
        const double kd = __builtin_bit_cast(double, 0x4338000000000000ULL + static_cast<unsigned long long>(k))
                          - shifter;
        const double two_s = s + s;
        const double ln_lo = two_s * z * p + kd * ln2_lo;
        const double ln_x = kd * ln2_hi + (two_s + ln_lo);
        const double out = vr_exp(y * ln_x);
        return x > 0.0 ? out : (x == 0.0 ? 0.0 : x);  // 0^y = 0; a NaN stays NaN
    };
"""

_SNIPPET = """
#if defined(__CUDA_ARCH__)
    return wp::pow(x, y);
#else
{lambda_}
    return static_cast<{cast}>(vr_pow(static_cast<double>(x), static_cast<double>(y)));
#endif
"""


_EXP_SNIPPET = """
#if defined(__CUDA_ARCH__)
    return wp::exp(x);
#else
{lambda_}
    return static_cast<{cast}>(vr_exp(static_cast<double>(x)));
#endif
"""


@functools.cache
def exp_funcs():
    """(exp32, exp64): e^x for float32 and float64 arguments x <= 0 (the CPU's ``vr_exp`` above, the float32
    one rounded from float64; CUDA's own ``exp``): the transfer table's exp(ratio ln(1 - a))."""

    @wp.func_native(_EXP_SNIPPET.format(lambda_=POW_LAMBDA, cast="float"))
    def vr_exp32(x: wp.float32) -> wp.float32:
        ...

    @wp.func_native(_EXP_SNIPPET.format(lambda_=POW_LAMBDA, cast="double"))
    def vr_exp64(x: wp.float64) -> wp.float64:
        ...

    return vr_exp32, vr_exp64


@functools.cache
def pow_funcs():
    """(pow32, pow64): x^y for float32 and float64 arguments, x in [0, 1] and y > 0 (the CPU's
    ``vr_pow`` above; CUDA's own ``pow``)."""

    @wp.func_native(_SNIPPET.format(lambda_=POW_LAMBDA, cast="float"))
    def vr_pow32(x: wp.float32, y: wp.float32) -> wp.float32:
        ...

    @wp.func_native(_SNIPPET.format(lambda_=POW_LAMBDA, cast="double"))
    def vr_pow64(x: wp.float64, y: wp.float64) -> wp.float64:
        ...

    return vr_pow32, vr_pow64
