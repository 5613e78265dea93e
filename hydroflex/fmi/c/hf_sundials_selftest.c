/* A self-test of a SUNDIALS build for the FMU's IDAS solver (hf_bdf.c), run by the export
 * before it links an FMU against the build: IDAS with the sparse KLU solver on y' = -y,
 * y(0) = 1, from 0 to 1 at rtol 1e-8; exit status 0 if y(1) = exp(-1). A build with other real
 * or index types (HF_SUNDIALS_INDEX_BITS) gives a wrong value, a failed call or a crash.
 * Not part of the FMU. SPDX-License-Identifier: MIT */
#include <math.h>
#include <stddef.h>

#include "sundials_api.h"
#include "sundials_selftest.h"   /* hf_selftest(), shared with the native driver */

int main(void) {
    double got = hf_selftest();
    return isfinite(got) && fabs(got - exp(-1.0)) < 1e-5 ? 0 : 5;
}
