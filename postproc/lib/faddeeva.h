#pragma once
/* Faddeeva function w(z) = exp(-z^2) erfc(-i z) of z = re + i im, computed by libcerf's w_of_z.
 * Plain-double interface usable from C and C++; implemented in faddeeva.c. */
#ifdef __cplusplus
extern "C" {
#endif

void mlpgr_faddeeva_w(double re, double im, double* w_re, double* w_im);

#ifdef __cplusplus
}
#endif
