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
#define _POSIX_C_SOURCE 200809L   /* write */
#include "hk_kernel.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "hk_pow10.h"

/* Three ways to the same text: on x86-64 one value at a time with SSE2 (which every x86-64
 * has) or, where the processor has AVX-512, eight at a time; elsewhere, or built with
 * HK_FORMAT_PORTABLE (as the ThreadSanitizer build is, so that the tests run it too), one
 * value in 64-bit words. hk_format_csv takes AVX-512 where the processor has it and `widest`
 * allows it, else the build's one-value way. */
#if defined(__SSE2__) && defined(__x86_64__) && !defined(HK_FORMAT_PORTABLE)
#include <immintrin.h>
#define HK_FORMAT_SSE2 1
#if defined(__GNUC__)
#define HK_FORMAT_AVX512 1
#endif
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

/* The text of a value from its parts: the sign, decimal exponent k, first digit, the 16
 * after it (ASCII in hi, then lo) and nd, the digits up to the last that is not 0. The 17
 * digits go straight to p in 8-byte stores, the decimal point put in by storing the digits
 * after it again one byte on (a copy through a buffer would load 16 bytes that narrower
 * stores had just written, and stall). */
static inline char *emit(int negative, char first, uint64_t hi, uint64_t lo, int k, int nd,
                         char *p) {
    uint64_t tail;
    *p = '-';
    p += negative;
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

/* Writes v at p, returns the end. Copies are of fixed size (no library calls), so it may
 * write up to HK_CSV_MAX_CHARS bytes beyond p although the text is at most 24 long. */
static char *write_double(double v, char *p) {
    uint64_t bits, m, n, hi, lo;
    int e, k, l, nd;
    char first;
    memcpy(&bits, &v, sizeof bits);
    e = (int)(bits >> 52 & 0x7ff);
    m = bits & 0xfffffffffffffULL;
    if (e == 0x7ff) return p + snprintf(p, HK_CSV_MAX_CHARS, "%.17g", v);   /* inf, nan */
    if (e == 0 && m == 0) {   /* common in results (signals at rest) */
        *p = '-';
        p += bits >> 63;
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
    return emit((int)(bits >> 63), first, hi, lo, k, nd, p);
}

#ifdef HK_FORMAT_AVX512
/* Eight values at a time on processors with AVX-512 (F, BW, DQ), the same arithmetic as
 * write_double, so the same text (tested against it): the table entries gathered, the high
 * half of m P from four 32-bit products, the first digit and the next 8 split off through
 * a double (off by at most 1, then corrected), four groups of 4 digits per value in the
 * 16-bit words of a 64-bit lane, spread into 16 lanes per value and divided as in
 * digits17. Zero, subnormal, inf and nan take write_double. */
#define AVX512 __attribute__((target("avx512f,avx512bw,avx512dq,avx2")))
#define BLOCK 64   /* values taken apart before they are written */

typedef struct {
    char digits[BLOCK][16];
    char first[BLOCK];
    int32_t k[BLOCK];
    uint32_t nonzero[BLOCK];
    uint64_t negative, other;   /* bit i: value i is negative, is not a normal number */
} parts;

/* the high 64 bits of a b, lane by lane, from 32-bit halves (no carry is lost: each sum
 * stays below 2^64) */
AVX512 static __m512i high_half(__m512i a, __m512i b) {
    const __m512i low32 = _mm512_set1_epi64(0xffffffff);
    __m512i ah = _mm512_srli_epi64(a, 32), bh = _mm512_srli_epi64(b, 32);
    __m512i mid1 = _mm512_add_epi64(_mm512_mul_epu32(ah, b),
                                    _mm512_srli_epi64(_mm512_mul_epu32(a, b), 32));
    __m512i mid2 = _mm512_add_epi64(_mm512_mul_epu32(a, bh), _mm512_and_si512(mid1, low32));
    return _mm512_add_epi64(_mm512_add_epi64(_mm512_mul_epu32(ah, bh),
                                             _mm512_srli_epi64(mid1, 32)),
                            _mm512_srli_epi64(mid2, 32));
}

/* scaled() in the lanes of `use`; ex the biased binary exponent */
AVX512 static __m512i scaled8(__m512i m, __m512i ex, __m512i k, __mmask8 use) {
    __m512i at = _mm512_slli_epi64(_mm512_sub_epi64(_mm512_set1_epi64(16 - HK_POW10_MIN), k), 1);
    __m512i p = _mm512_mask_i64gather_epi64(_mm512_setzero_si512(), use, at, HK_POW10, 8);
    __m512i b = _mm512_cvtepi32_epi64(_mm512_mask_i64gather_epi32(
        _mm256_setzero_si256(), use, at, &HK_POW10[0].e, 8));
    __m512i shift = _mm512_sub_epi64(_mm512_sub_epi64(_mm512_set1_epi64(1086 - 65), ex), b);
    __m512i top = _mm512_srlv_epi64(high_half(m, p), shift);
    return _mm512_srli_epi64(_mm512_add_epi64(top, _mm512_set1_epi64(1)), 1);
}

AVX512 static void take_apart8(const double *v, __mmask8 valid, parts *d, int at) {
    const __m512i one = _mm512_set1_epi64(1), e16 = _mm512_set1_epi64((long long)E16);
    const __m512i e17 = _mm512_set1_epi64((long long)E17);
    const __m512i inv = _mm512_set1_epi64(0xd1b71759), tenk = _mm512_set1_epi64(10000);
    const __m512i e8 = _mm512_set1_epi64(E8), ten = _mm512_set1_epi16(10);
    /* digits17's D_j and S_j, j = 0..3 in the words of each 64-bit lane */
    const __m512i div = _mm512_set1_epi64((long long)0x8000cccda3d820c5ULL);
    const __m512i rest = _mm512_set1_epi64((long long)0x8000080001000080ULL);
    const __m512i spread = _mm512_set_epi16(7, 7, 7, 7, 6, 6, 6, 6, 5, 5, 5, 5, 4, 4, 4, 4,
                                            3, 3, 3, 3, 2, 2, 2, 2, 1, 1, 1, 1, 0, 0, 0, 0);
    __m512i bits = _mm512_maskz_loadu_epi64(valid, v);
    __m512i ex = _mm512_and_si512(_mm512_srli_epi64(bits, 52), _mm512_set1_epi64(0x7ff));
    __mmask8 use = valid & _mm512_cmpneq_epi64_mask(ex, _mm512_setzero_si512()) &
                   _mm512_cmpneq_epi64_mask(ex, _mm512_set1_epi64(0x7ff));
    __m512i m = _mm512_slli_epi64(
        _mm512_or_si512(_mm512_and_si512(bits, _mm512_set1_epi64(0xfffffffffffffLL)),
                        _mm512_set1_epi64(1LL << 52)), 11);
    __m512i l = _mm512_sub_epi64(ex, _mm512_set1_epi64(1023));
    __m512i k = _mm512_srai_epi64(_mm512_mul_epi32(l, _mm512_set1_epi64(78913)), 18);
    __m512i n = scaled8(m, ex, k, use), q, r, h, groups, g[4];
    __mmask8 up = _mm512_mask_cmpge_epu64_mask(use, n, e17);
    __mmask8 down = _mm512_mask_cmplt_epu64_mask(use, n, e16);
    int t;
    if (up | down) {
        k = _mm512_mask_add_epi64(k, up, k, one);
        k = _mm512_mask_sub_epi64(k, down, k, one);
        n = _mm512_mask_mov_epi64(n, up | down, scaled8(m, ex, k, up | down));
        up = _mm512_mask_cmpge_epu64_mask(use, n, e17);   /* rounded up to 10^17 */
        n = _mm512_mask_mov_epi64(n, up, e16);
        k = _mm512_mask_add_epi64(k, up, k, one);
    }
    /* n = h 10^8 + r: h through a double, within 1 of n / 10^8 (n < 2^57) */
    h = _mm512_cvttpd_epu64(_mm512_mul_pd(_mm512_cvtepu64_pd(n), _mm512_set1_pd(1e-8)));
    r = _mm512_sub_epi64(n, _mm512_mul_epu32(h, e8));
    up = _mm512_cmpgt_epi64_mask(_mm512_setzero_si512(), r);
    h = _mm512_mask_sub_epi64(h, up, h, one);
    r = _mm512_mask_add_epi64(r, up, r, e8);
    up = _mm512_cmpge_epi64_mask(r, e8);
    h = _mm512_mask_add_epi64(h, up, h, one);
    r = _mm512_mask_sub_epi64(r, up, r, e8);
    /* groups: h = (first 10^4 + a0) 10^4 + a1, r = b0 10^4 + b1 */
    q = _mm512_srli_epi64(_mm512_mul_epu32(h, inv), 45);
    g[1] = _mm512_sub_epi64(h, _mm512_mul_epu32(q, tenk));
    h = _mm512_srli_epi64(_mm512_mul_epu32(q, inv), 45);   /* the first digit */
    g[0] = _mm512_sub_epi64(q, _mm512_mul_epu32(h, tenk));
    g[2] = _mm512_srli_epi64(_mm512_mul_epu32(r, inv), 45);
    g[3] = _mm512_sub_epi64(r, _mm512_mul_epu32(g[2], tenk));
    groups = _mm512_slli_epi16(_mm512_or_si512(
        _mm512_or_si512(g[0], _mm512_slli_epi64(g[1], 16)),
        _mm512_or_si512(_mm512_slli_epi64(g[2], 32), _mm512_slli_epi64(g[3], 48))), 2);
    for (t = 0; t < 4; t++) {   /* values 2t, 2t + 1: group j of value v (word 4v + j) in 4 lanes */
        __m512i x = _mm512_permutexvar_epi16(
            _mm512_add_epi16(spread, _mm512_set1_epi16((short)(8 * t))), groups);
        __mmask32 nz;
        x = _mm512_mulhi_epu16(_mm512_mulhi_epu16(x, div), rest);
        x = _mm512_sub_epi16(x, _mm512_slli_epi64(_mm512_mullo_epi16(x, ten), 16));
        nz = _mm512_test_epi16_mask(x, x);
        _mm256_storeu_si256((__m256i *)d->digits[at + 2 * t],
                            _mm256_add_epi8(_mm512_cvtepi16_epi8(x), _mm256_set1_epi8('0')));
        d->nonzero[at + 2 * t] = nz & 0xffffu;
        d->nonzero[at + 2 * t + 1] = nz >> 16;
    }
    _mm_storel_epi64((__m128i *)(d->first + at),
                     _mm_add_epi8(_mm512_cvtepi64_epi8(h), _mm_set1_epi8('0')));
    _mm256_storeu_si256((__m256i *)(d->k + at), _mm512_cvtepi64_epi32(k));
    d->negative |= (uint64_t)_mm512_movepi64_mask(bits) << at;
    d->other |= (uint64_t)(uint8_t)~use << at;
}

AVX512 static size_t format_avx512(const double *time, const double *values, size_t rows,
                                   size_t columns, char *out) {
    size_t total = rows * columns, base, i, r = 0, c = 0;
    char *p = out;
    parts d;
    for (base = 0; base < total; base += BLOCK) {
        size_t count = total - base < BLOCK ? total - base : BLOCK;
        int at;
        d.negative = d.other = 0;
        for (at = 0; (size_t)at < count; at += 8) {
            size_t left = count - (size_t)at;
            take_apart8(values + base + at, (__mmask8)(left >= 8 ? 0xff : (1u << left) - 1), &d,
                        at);
        }
        for (i = 0; i < count; i++) {
            if (c == 0) {
                p = write_double(time[r], p);
                *p++ = ',';
            }
            if (d.other >> i & 1) {
                p = write_double(values[base + i], p);
            } else {
                uint64_t hi, lo;
                uint32_t nz = d.nonzero[i];
                memcpy(&hi, d.digits[i], 8);
                memcpy(&lo, d.digits[i] + 8, 8);
                p = emit((int)(d.negative >> i & 1), d.first[i], hi, lo, d.k[i],
                         nz ? 33 - __builtin_clz(nz) : 1, p);
            }
            if (++c == columns) {
                *p++ = '\n';
                c = 0;
                r++;
            } else {
                *p++ = ',';
            }
        }
    }
    return (size_t)(p - out);
}
#endif

size_t hk_csv_capacity(size_t rows, size_t columns) {
    return rows * (columns + 1) * HK_CSV_MAX_CHARS;
}

int hk_csv_widest(void) {
#ifdef HK_FORMAT_AVX512
    if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
        __builtin_cpu_supports("avx512dq"))
        return HK_CSV_AVX512;
#endif
#ifdef HK_FORMAT_SSE2
    return HK_CSV_SSE2;
#else
    return HK_CSV_PORTABLE;
#endif
}

size_t hk_format_csv(const double *time, const double *values, size_t rows, size_t columns,
                     char *out, size_t cap, int widest) {
    size_t r, c;
    char *p = out;
    if (cap < hk_csv_capacity(rows, columns)) return 0;
#ifdef HK_FORMAT_AVX512
    if (columns && widest >= HK_CSV_AVX512 && hk_csv_widest() == HK_CSV_AVX512)
        return format_avx512(time, values, rows, columns, out);
#else
    (void)widest;   /* one path only */
#endif
    for (r = 0; r < rows; r++) {
        for (c = 0; c <= columns; c++) {   /* one call site, so that it is inlined */
            p = write_double(c ? values[r * columns + c - 1] : time[r], p);
            *p++ = c < columns ? ',' : '\n';
        }
    }
    return (size_t)(p - out);
}

long long hk_write_csv(int fd, const double *time, const double *values, size_t rows,
                       size_t columns, char *buf, size_t size, int widest) {
    size_t block = size / hk_csv_capacity(1, columns), r, n, done;
    long long total = 0;
    ssize_t w;
    if (!block) return -EINVAL;
    for (r = 0; r < rows; r += block) {
        n = hk_format_csv(time + r, values + r * columns, rows - r < block ? rows - r : block,
                          columns, buf, size, widest);
        for (done = 0; done < n; done += (size_t)w) {
            w = write(fd, buf + done, n - done);
            if (w < 0 && errno != EINTR) return -errno;
            if (w < 0) w = 0;
        }
        total += (long long)n;
    }
    return total;
}
