"""The opacity correction's power ``(1 - a)^r`` of float32 frames on the CPU, one C++ body for the generic
and the batched list pass (rendering model §4; docs/accuracy.md, "The opacity correction's power"); the same
for the transfer table's ``exp`` and a spot light's ``acos``.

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
    constexpr double ln2_hi = 6.93147180369123816490e-01, ln2_lo = 1.90821492927058770002e-10;
    constexpr double shifter = 6755399441055744.0;  // 1.5 * 2^52: adding it rounds to a whole number
    auto vr_exp = [](double t) -> double {
#pragma clang fp contract(off)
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


def _native(cuda: str, lambdas: str, call: str, cast: str) -> str:
    """The C++ of a func_native: CUDA's own ``cuda``, else ``call`` on the lambdas, cast to ``cast``."""
    return f"""
#if defined(__CUDA_ARCH__)
    return {cuda};
#else
{lambdas}
    return static_cast<{cast}>({call});
#endif
"""


@functools.cache
def exp_funcs():
    """(exp32, exp64): e^x for float32 and float64 arguments x <= 0 (the CPU's ``vr_exp`` above, the float32
    one rounded from float64; CUDA's own ``exp``): the transfer table's exp(ratio ln(1 - a))."""

    @wp.func_native(_native("wp::exp(x)", POW_LAMBDA, "vr_exp(static_cast<double>(x))", "float"))
    def vr_exp32(x: wp.float32) -> wp.float32:
        ...

    @wp.func_native(_native("wp::exp(x)", POW_LAMBDA, "vr_exp(static_cast<double>(x))", "double"))
    def vr_exp64(x: wp.float64) -> wp.float64:
        ...

    return vr_exp32, vr_exp64


_POW_CALL = "vr_pow(static_cast<double>(x), static_cast<double>(y))"


@functools.cache
def pow_funcs():
    """(pow32, pow64): x^y for float32 and float64 arguments, x in [0, 1] and y > 0 (the CPU's
    ``vr_pow`` above; CUDA's own ``pow``)."""

    @wp.func_native(_native("wp::pow(x, y)", POW_LAMBDA, _POW_CALL, "float"))
    def vr_pow32(x: wp.float32, y: wp.float32) -> wp.float32:
        ...

    @wp.func_native(_native("wp::pow(x, y)", POW_LAMBDA, _POW_CALL, "double"))
    def vr_pow64(x: wp.float64, y: wp.float64) -> wp.float64:
        ...

    return vr_pow32, vr_pow64


# C++: a lambda ``vr_acos(x)`` = arccos(x) for x in [-1, 1] (a NaN stays NaN), a spot light's angle in its
# soft edge: acos x = pi/2 - asin x for |x| <= 1/2, else 2 asin s (pi - 2 asin s for x < 0) with
# s = sqrt((1 - |x|) / 2) <= 1/2; asin s = s + s z P(z), z = s^2 <= 1/4, P the series to z^23 (the rest is
# below 2^-58 of asin s), in Estrin's form.
ACOS_LAMBDA = r"""
    auto vr_acos = [](double x) -> double {
#pragma clang fp contract(off)
        const double ax = x < 0.0 ? -x : x;
        const bool far = ax > 0.5;
        const double z = far ? (1.0 - ax) * 0.5 : ax * ax;  // (1 - |x| exact for |x| >= 1/2)
        const double s = far ? wp::sqrt(z) : ax;
        const double a0 = 0.16666666666666666 + z * 0.075;
        const double a1 = 0.044642857142857144 + z * 0.030381944444444444;
        const double a2 = 0.022372159090909092 + z * 0.017352764423076924;
        const double a3 = 0.01396484375 + z * 0.011551800896139705;
        const double a4 = 0.009761609529194078 + z * 0.008390335809616815;
        const double a5 = 0.0073125258735988454 + z * 0.006447210311889649;
        const double a6 = 0.005740037670841924 + z * 0.005153309682319905;
        const double a7 = 0.004660143486915096 + z * 0.004240907093679363;
        const double a8 = 0.003880964558837669 + z * 0.0035692053938259347;
        const double a9 = 0.003297059503473485 + z * 0.0030578216492580306;
        const double a10 = 0.002846178401108942 + z * 0.00265787063820729;
        const double a11 = 0.0024894486782468836 + z * 0.002338091892111975;
        const double z2 = z * z, z4 = z2 * z2, z8 = z4 * z4, z16 = z8 * z8;
        const double b0 = a0 + z2 * a1;
        const double b1 = a2 + z2 * a3;
        const double b2 = a4 + z2 * a5;
        const double b3 = a6 + z2 * a7;
        const double b4 = a8 + z2 * a9;
        const double b5 = a10 + z2 * a11;
        const double c0 = b0 + z4 * b1;
        const double c1 = b2 + z4 * b3;
        const double c2 = b4 + z4 * b5;
        const double d0 = c0 + z8 * c1;
        const double poly = d0 + z16 * c2;
        const double asin_s = s + s * z * poly;
        const double near_x = 1.5707963267948966 - (x < 0.0 ? -asin_s : asin_s);  // pi/2 - asin x
        const double far_x = x < 0.0 ? 3.141592653589793 - 2.0 * asin_s : 2.0 * asin_s;
        return far ? far_x : near_x;
    };
"""

@functools.cache
def acos_func():
    """acos32(x): arccos of a float32 x in [-1, 1], the correctly rounded float32 of ``vr_acos`` on the CPU
    (CUDA's own ``acosf``): a spot light's angle in its soft edge (lighting.py spot_factor)."""

    @wp.func_native(_native("wp::acos(x)", ACOS_LAMBDA, "vr_acos(static_cast<double>(x))", "float"))
    def vr_acos32(x: wp.float32) -> wp.float32:
        ...

    return vr_acos32
