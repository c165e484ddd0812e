/* Bridge from C++ to libcerf's Faddeeva function w(z) = exp(-z^2) erfc(-i z) (libcerf 1.3, C99
 * double _Complex API). Real and imaginary parts travel as plain doubles so the C++ side never
 * includes <cerf.h> / <complex.h>. */
#include <cerf.h>

#include "faddeeva.h"

void mlpgr_faddeeva_w(double re, double im, double* w_re, double* w_im) {
  const double _Complex w = w_of_z(re + im * I);
  *w_re = creal(w);
  *w_im = cimag(w);
}
