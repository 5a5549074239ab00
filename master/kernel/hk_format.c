/* CSV rows for the result writer: 17 significant digits per value, which is enough for any
 * double to read back exactly, in integer arithmetic (about a thirtieth of the cost of
 * printf("%.17g")).
 *
 * Why it is exact: v = m 2^e (m < 2^53). With 10^k <= v < 10^(k+1) and s = 16 - k, the table
 * (hk_pow10.h) holds 10^s = P 2^b (1 + eta), 2^63 <= P < 2^64, |eta| <= 2^-64. The product
 * m P is exact in 128 bits, so N = round(m P 2^(e+b)) is within 0.5 + 1e17 2^-64 = 0.5055 of
 * v 10^s, and D = N 10^-s within 0.5055 10^(k-16) <= 5.06e-17 v of v: less than half a unit
 * in the last place of v (more than 2^-54 v = 5.55e-17 v; for subnormals the unit is larger
 * still), so a correctly rounded reader returns v. The digits need not be those of
 * printf("%.17g") (they may differ in the last digit where v 10^s is within 0.006 of a
 * half); the test suite checks the round trip on random bit patterns. */
#include "hk_kernel.h"

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "hk_pow10.h"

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

/* round(m 10^s 2^e) for m < 2^53; the shift is 8 .. 66 for every double, also with the
 * decimal exponent one off (worked out from the table's exponents) */
static uint64_t scaled(uint64_t m, int e, int s) {
    u128 x = (u128)m * HK_POW10[s - HK_POW10_MIN].m;
    int shift = -(e + HK_POW10[s - HK_POW10_MIN].e);
    return ((uint64_t)(x >> (shift - 1)) + 1) >> 1;
}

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
    if (e) {
        m |= 1ULL << 52;
        e -= 1075;
        l = 52;
    } else {   /* subnormal */
        e = -1074;
        for (l = 51; !(m >> l); l--) {
        }
    }
    l += e;   /* floor(log2 v) */
    k = l >= 0 ? (l * 78913) >> 18 : -((-l * 78913 + 262143) >> 18);   /* ~ floor(log10 v) */
    n = scaled(m, e, 16 - k);
    if (n >= E17) n = scaled(m, e, 16 - ++k);
    else if (n < E16) n = scaled(m, e, 16 - --k);
    if (n >= E17) {   /* rounded up to 10^17 */
        n = E16;
        k++;
    }
    first = (char)('0' + n / E16);
    n %= E16;
    hi = digits8((uint32_t)(n / E8));
    lo = digits8((uint32_t)(n % E8));
    nd = lo ? 17 - __builtin_clzll(lo) / 8 : hi ? 9 - __builtin_clzll(hi) / 8 : 1;
    hi += ASCII_ZEROS;
    lo += ASCII_ZEROS;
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
