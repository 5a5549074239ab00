/* CSV rows for the result writer: 17 significant digits per value, which is enough for any
 * double to read back exactly, in integer arithmetic (about a twentieth of the cost of
 * printf("%.17g")).
 *
 * Why it is exact: v = m 2^e (m < 2^64, at most 53 bits set). With 10^k <= v < 10^(k+1) and
 * s = 16 - k, the table (hk_pow10.h) holds 10^s = P 2^b (1 + eta), 2^63 <= P < 2^64,
 * |eta| <= 2^-64. The product m P is exact in 128 bits, so N = round(m P 2^(e+b)) is within
 * 0.5 + 1e17 2^-64 = 0.5055 of v 10^s, and D = N 10^-s within 0.5055 10^(k-16) <= 5.06e-17 v
 * of v: less than half a unit in the last place of v (more than 2^-54 v = 5.55e-17 v; for
 * subnormals the unit is larger still), so a correctly rounded reader returns v. The digits
 * need not be those of printf("%.17g") (they may differ in the last digit where v 10^s is
 * within 0.006 of a half); the test suite checks the round trip on random bit patterns. */
#include "hk_kernel.h"

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "hk_pow10.h"

/* SSE2 (every x86-64) turns the digits into bytes in 16-bit lanes; elsewhere, or built with
 * HK_FORMAT_PORTABLE (as the sanitizer build is, so that the tests run both), 64-bit words. */
#if defined(__SSE2__) && defined(__x86_64__) && !defined(HK_FORMAT_PORTABLE)
#include <emmintrin.h>
#define HK_FORMAT_SSE2 1
#endif

static const char PAIRS[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

#ifndef __SIZEOF_INT128__
#error "hk_format.c needs unsigned __int128 (gcc or clang on a 64-bit target)"
#endif
#if __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "hk_format.c stores digits in little-endian byte order"
#endif
__extension__ typedef unsigned __int128 u128;
#define ASCII_ZEROS 0x3030303030303030ULL

#define E8 100000000u
#define E16 10000000000000000ULL
#define E17 100000000000000000ULL

/* round(m 10^s 2^e) for 2^63 <= m < 2^64. Only the product's high half is needed: it is
 * shifted right by 3 .. 13 for every double, also with the decimal exponent one off
 * (worked out from the table's exponents; tested), and the floor of a shift is the same
 * with the low half dropped first. */
static uint64_t scaled(uint64_t m, int e, int s) {
    uint64_t top = (uint64_t)((u128)m * HK_POW10[s - HK_POW10_MIN].m >> 64);
    return ((top >> (-(e + HK_POW10[s - HK_POW10_MIN].e) - 65)) + 1) >> 1;
}

/* n < 10^17 as its first digit (returned), its other 16 digits (ASCII, the most significant
 * in the lowest byte of hi, then lo) and nd, the digits up to the last that is not 0. */
#ifdef HK_FORMAT_SSE2
/* Four groups of 4 digits, each repeated in four 16-bit lanes; lane j of a group g gets
 * q_j = g / 10^(3-j) as (4g D_j >> 16) S_j >> 16, S_j a power of two, so in all
 * g D_j >> (30 - log2 S_j) with D_j = 2^k / 10^(3-j) rounded up, exact for g < 10^4 (the
 * test suite checks every g), and the digit is q_j less 10 q_(j-1). The groups come from
 * x / 10^4 = x 0xd1b71759 >> 45, exact for x < 2^32 (worked out in the tests). */
static int digits17(uint64_t n, uint64_t *hi, uint64_t *lo, int *nd) {
    const __m128i inv = _mm_set1_epi32((int)0xd1b71759u), tenk = _mm_set1_epi32(10000);
    const __m128i div = _mm_setr_epi16(8389, (short)41944, (short)52429, (short)32768,
                                       8389, (short)41944, (short)52429, (short)32768);
    const __m128i rest = _mm_setr_epi16(128, 256, 2048, (short)32768,
                                        128, 256, 2048, (short)32768);
    uint64_t h = n / E8;   /* the first digit and the next 8 in lane 0, the last 8 in lane 1 */
    __m128i x = _mm_set_epi64x((long long)(n - h * E8), (long long)h);
    __m128i q = _mm_srli_epi64(_mm_mul_epu32(x, inv), 45);
    __m128i r = _mm_sub_epi32(x, _mm_mul_epu32(q, tenk));
    __m128i q2 = _mm_srli_epi64(_mm_mul_epu32(q, inv), 45);   /* lane 0: the first digit */
    __m128i a = _mm_unpacklo_epi64(_mm_sub_epi32(q, _mm_mul_epu32(q2, tenk)), r);
    __m128i b = _mm_unpackhi_epi64(q, r);
    unsigned nonzero;
    a = _mm_shufflehi_epi16(_mm_shufflelo_epi16(_mm_slli_epi16(a, 2), 0), 0);
    b = _mm_shufflehi_epi16(_mm_shufflelo_epi16(_mm_slli_epi16(b, 2), 0), 0);
    a = _mm_mulhi_epu16(_mm_mulhi_epu16(a, div), rest);
    b = _mm_mulhi_epu16(_mm_mulhi_epu16(b, div), rest);
    a = _mm_sub_epi16(a, _mm_slli_epi64(_mm_mullo_epi16(a, _mm_set1_epi16(10)), 16));
    b = _mm_sub_epi16(b, _mm_slli_epi64(_mm_mullo_epi16(b, _mm_set1_epi16(10)), 16));
    a = _mm_packus_epi16(a, b);
    nonzero = ~(unsigned)_mm_movemask_epi8(_mm_cmpeq_epi8(a, _mm_setzero_si128())) & 0xffffu;
    *nd = nonzero ? 33 - __builtin_clz(nonzero) : 1;
    a = _mm_add_epi8(a, _mm_set1_epi8('0'));
    *hi = (uint64_t)_mm_cvtsi128_si64(a);
    *lo = (uint64_t)_mm_cvtsi128_si64(_mm_unpackhi_epi64(a, a));
    return _mm_cvtsi128_si32(q2);
}
#else
/* x < 10^8 as 8 digit values, one a byte, the first in the lowest byte: two halves of 4
 * digits in the 32-bit lanes, then pairs in 16-bit, then digits in 8-bit lanes, each split by
 * a multiply-shift that is exact in its range (a / 100 = a 10486 >> 20 for a < 10^4,
 * w / 10 = w 103 >> 10 for w < 100; tested) */
static uint64_t digits8(uint32_t x) {
    uint64_t z = (uint64_t)(x / 10000u) | (uint64_t)(x % 10000u) << 32;
    uint64_t h = (z * 10486u >> 20) & 0x0000007f0000007fULL;
    uint64_t w = h | (z - h * 100u) << 16;
    uint64_t t = (w * 103u >> 10) & 0x000f000f000f000fULL;
    return t | (w - t * 10u) << 8;
}

static int digits17(uint64_t n, uint64_t *hi, uint64_t *lo, int *nd) {
    uint64_t rest = n % E16;
    *hi = digits8((uint32_t)(rest / E8));
    *lo = digits8((uint32_t)(rest % E8));
    *nd = *lo ? 17 - __builtin_clzll(*lo) / 8 : *hi ? 9 - __builtin_clzll(*hi) / 8 : 1;
    *hi += ASCII_ZEROS;
    *lo += ASCII_ZEROS;
    return (int)(n / E16);
}
#endif

/* Writes v at p, returns the end. Copies are of fixed size (no library calls), so it may
 * write up to HK_CSV_MAX_CHARS bytes beyond p although the text is at most 24 long. */
static char *write_double(double v, char *p) {
    uint64_t bits, m, n, hi, lo, tail;
    int e, k, l, nd;
    char first;
    memcpy(&bits, &v, sizeof bits);
    e = (int)(bits >> 52 & 0x7ff);
    m = bits & 0xfffffffffffffULL;
    if (e == 0x7ff) return p + snprintf(p, HK_CSV_MAX_CHARS, "%.17g", v);   /* inf, nan */
    if (bits >> 63) *p++ = '-';
    if (e == 0 && m == 0) {   /* common in results (signals at rest) */
        *p++ = '0';
        return p;
    }
    if (e) {   /* v = m 2^e with m normalised to 2^63 <= m < 2^64 */
        m = (m | 1ULL << 52) << 11;
        e -= 1086;
    } else {   /* subnormal */
        l = __builtin_clzll(m);
        m <<= l;
        e = -1074 - l;
    }
    l = e + 63;   /* floor(log2 v) */
    k = l >= 0 ? (l * 78913) >> 18 : -((-l * 78913 + 262143) >> 18);   /* ~ floor(log10 v) */
    n = scaled(m, e, 16 - k);
    if (n >= E17) n = scaled(m, e, 16 - ++k);
    else if (n < E16) n = scaled(m, e, 16 - --k);
    if (n >= E17) {   /* rounded up to 10^17 */
        n = E16;
        k++;
    }
    first = (char)('0' + digits17(n, &hi, &lo, &nd));
    /* The 17 digits "first hi lo" go straight to p in 8-byte stores, the decimal point put in
     * by storing the digits after it again one byte on (a copy through a buffer would load
     * 16 bytes that narrower stores had just written, and stall). */
    if (k >= 0 && k < 17) {   /* fixed notation where %g has it: 1e-4 <= |v| < 1e17 */
        p[0] = first;
        memcpy(p + 1, &hi, 8);
        memcpy(p + 9, &lo, 8);
        if (nd <= k + 1) return p + k + 1;
        if (k < 8) {   /* the point among hi's digits (k < 16 here: nd > k + 1) */
            tail = hi >> (8 * k);
            memcpy(p + k + 2, &tail, 8);
            memcpy(p + 10, &lo, 8);
        } else {
            tail = lo >> (8 * (k - 8));
            memcpy(p + k + 2, &tail, 8);
        }
        p[k + 1] = '.';
        return p + nd + 1;
    }
    if (k < 0 && k >= -4) {
        memcpy(p, "0.000000", 8);
        p[1 - k] = first;
        memcpy(p + 2 - k, &hi, 8);
        memcpy(p + 10 - k, &lo, 8);
        return p + 1 - k + nd;
    }
    p[0] = first;
    p[1] = '.';
    memcpy(p + 2, &hi, 8);
    memcpy(p + 10, &lo, 8);
    p += nd > 1 ? nd + 1 : 1;
    *p++ = 'e';
    *p++ = k < 0 ? '-' : '+';
    if (k < 0) k = -k;
    if (k >= 100) {
        *p++ = (char)('0' + k / 100);
        k %= 100;
    }
    memcpy(p, PAIRS + 2 * k, 2);
    return p + 2;
}

size_t hk_csv_capacity(size_t rows, size_t columns) {
    return rows * (columns + 1) * HK_CSV_MAX_CHARS;
}

size_t hk_format_csv(const double *time, const double *values, size_t rows, size_t columns,
                     char *out, size_t cap) {
    size_t r, c;
    char *p = out;
    if (cap < hk_csv_capacity(rows, columns)) return 0;
    for (r = 0; r < rows; r++) {
        for (c = 0; c <= columns; c++) {   /* one call site, so that it is inlined */
            p = write_double(c ? values[r * columns + c - 1] : time[r], p);
            *p++ = c < columns ? ',' : '\n';
        }
    }
    return (size_t)(p - out);
}

const char *hk_csv_digits(void) {
#ifdef HK_FORMAT_SSE2
    return "sse2";
#else
    return "portable";
#endif
}
