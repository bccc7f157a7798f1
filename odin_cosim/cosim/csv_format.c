/* ------------------------------------------------------------------------
 * odin-cosim: the rows of trajectory.csv, formatted in C.
 *
 * Exactly what pandas' DataFrame.to_csv(index=False, float_format="%.10g")
 * writes for a frame of float columns and text columns: each number as
 * "%.10g" formats it (the correctly rounded 10 significant digits, the
 * shorter of fixed and exponent notation by C's %g rule, trailing zeros
 * dropped), NaN as the empty field, "inf" / "-inf", a text cell as it is
 * (the caller guarantees it needs no quoting), fields separated by ',' and
 * rows ended by '\n'.
 *
 * A number is scaled to a 10-digit integer in double arithmetic (an error of
 * a few units in the last place, ~1e-6 on the integer); where that is too
 * near a rounding tie to be sure of the correctly rounded digits, and for
 * magnitudes outside [1e-290, 1e290], snprintf("%.10g") formats it instead,
 * so the text is always printf's.
 *
 * Plain C ABI (called through ctypes):
 *   long odin_csv_rows(const double *values, long n_rows, int n_cols,
 *                      const int *text_column, const char *const *texts,
 *                      int n_texts, char *out, long capacity)
 *     values       n_rows x n_cols, row-major; for a text column the cell
 *                  holds the index of its text in texts[]
 *     text_column  n_cols flags: 1 for a text column
 *   returns the bytes written, -1 when capacity is too small, -2 for a text
 *   index outside texts[].
 * ---------------------------------------------------------------------- */
#include <math.h>
#include <stdio.h>
#include <string.h>

#define ODIN_CSV_NUMBER_MAX 32 /* "%.10g" needs at most 17 characters */
#define ODIN_CSV_DIGITS 10
#define ODIN_CSV_TIE_GUARD 1e-3 /* |fraction - 0.5| below this: printf decides */

static double odin_pow10(int k) {
  static const double exact[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                   1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  if (k >= 0 && k <= 22) return exact[k];
  return pow(10.0, k);
}

/* printf's "%.10g" of v into out (at least ODIN_CSV_NUMBER_MAX bytes); returns the length */
static int odin_format_g10(double v, char *out) {
  double a = fabs(v);
  if (a == 0.0) return v == 0.0 && signbit(v) ? (memcpy(out, "-0", 2), 2) : (out[0] = '0', 1);
  if (!(a >= 1e-290 && a <= 1e290)) return snprintf(out, ODIN_CSV_NUMBER_MAX, "%.10g", v);
  int e = (int)floor(log10(a));
  int k = ODIN_CSV_DIGITS - 1 - e;
  double s = k >= 0 ? a * odin_pow10(k) : a / odin_pow10(-k);
  if (s < 1e9) { e -= 1; k += 1; s = k >= 0 ? a * odin_pow10(k) : a / odin_pow10(-k); }
  else if (s >= 1e10) { e += 1; k -= 1; s = k >= 0 ? a * odin_pow10(k) : a / odin_pow10(-k); }
  if (s < 1e9 || s >= 1e10) return snprintf(out, ODIN_CSV_NUMBER_MAX, "%.10g", v);
  double whole = floor(s);
  double fraction = s - whole;
  if (fabs(fraction - 0.5) < ODIN_CSV_TIE_GUARD) return snprintf(out, ODIN_CSV_NUMBER_MAX, "%.10g", v);
  long long m = (long long)whole + (fraction > 0.5 ? 1 : 0);
  if (m >= 10000000000LL) { m /= 10; e += 1; }
  char d[ODIN_CSV_DIGITS];
  for (int i = ODIN_CSV_DIGITS - 1; i >= 0; i--) { d[i] = (char)('0' + m % 10); m /= 10; }
  int last = ODIN_CSV_DIGITS - 1; /* last significant digit after dropping trailing zeros */
  while (last > 0 && d[last] == '0') last--;
  int n = 0;
  if (v < 0) out[n++] = '-';
  if (e >= -4 && e < ODIN_CSV_DIGITS) { /* fixed notation */
    if (e >= 0) {
      for (int i = 0; i <= e; i++) out[n++] = d[i];
      if (last > e) { out[n++] = '.'; for (int i = e + 1; i <= last; i++) out[n++] = d[i]; }
    } else {
      out[n++] = '0'; out[n++] = '.';
      for (int i = 0; i < -e - 1; i++) out[n++] = '0';
      for (int i = 0; i <= last; i++) out[n++] = d[i];
    }
  } else { /* exponent notation: d.ddde+XX */
    out[n++] = d[0];
    if (last > 0) { out[n++] = '.'; for (int i = 1; i <= last; i++) out[n++] = d[i]; }
    out[n++] = 'e';
    out[n++] = e < 0 ? '-' : '+';
    int x = e < 0 ? -e : e;
    if (x >= 100) { out[n++] = (char)('0' + x / 100); x %= 100; }
    out[n++] = (char)('0' + x / 10);
    out[n++] = (char)('0' + x % 10);
  }
  return n;
}

long odin_csv_rows(const double *values, long n_rows, int n_cols, const int *text_column,
                   const char *const *texts, int n_texts, char *out, long capacity) {
  long pos = 0;
  for (long i = 0; i < n_rows; i++) {
    const double *row = values + i * (long)n_cols;
    for (int j = 0; j < n_cols; j++) {
      double v = row[j];
      if (j > 0) {
        if (pos + 1 > capacity) return -1;
        out[pos++] = ',';
      }
      if (text_column[j]) {
        long k = (long)v;
        if (!(v >= 0) || k >= n_texts || (double)k != v) return -2;
        size_t len = strlen(texts[k]);
        if (pos + (long)len > capacity) return -1;
        memcpy(out + pos, texts[k], len);
        pos += (long)len;
      } else if (isnan(v)) {
        continue; /* NaN: the empty field */
      } else if (isinf(v)) {
        if (pos + 4 > capacity) return -1;
        if (v < 0) out[pos++] = '-';
        memcpy(out + pos, "inf", 3);
        pos += 3;
      } else {
        if (pos + ODIN_CSV_NUMBER_MAX > capacity) return -1;
        pos += odin_format_g10(v, out + pos);
      }
    }
    if (pos + 1 > capacity) return -1;
    out[pos++] = '\n';
  }
  return pos;
}
