/* A self-test of a SUNDIALS build for the FMU's IDAS solver (hf_bdf.c), run by the export
 * before it links an FMU against the build: IDAS with the sparse KLU solver on y' = -y,
 * y(0) = 1, from 0 to 1 at rtol 1e-8; exit status 0 if y(1) = exp(-1). A build with other real
 * or index types (HF_SUNDIALS_INDEX_BITS) gives a wrong value, a failed call or a crash.
 * Not part of the FMU. SPDX-License-Identifier: MIT */
#include <math.h>
#include <stddef.h>

#include "sundials_api.h"

static int res(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr, void* ud) {
    (void)t; (void)ud;
    N_VGetArrayPointer(rr)[0] = N_VGetArrayPointer(yp)[0] + N_VGetArrayPointer(yy)[0];
    return 0;
}

static int jac(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector yp, N_Vector rr, SUNMatrix J, void* ud,
               N_Vector t1, N_Vector t2, N_Vector t3) {
    (void)t; (void)yy; (void)yp; (void)rr; (void)ud; (void)t1; (void)t2; (void)t3;
    SUNSparseMatrix_IndexPointers(J)[0] = 0;
    SUNSparseMatrix_IndexPointers(J)[1] = 1;
    SUNSparseMatrix_IndexValues(J)[0] = 0;
    SUNSparseMatrix_Data(J)[0] = 1.0 + cj;
    return 0;
}

int main(void) {
    SUNContext ctx = NULL;
    if (SUNContext_Create(NULL, &ctx)) return 2;
    N_Vector y = N_VNew_Serial(1, ctx), yp = N_VNew_Serial(1, ctx);
    SUNMatrix A = SUNSparseMatrix(1, 1, 1, CSC_MAT, ctx);
    void* mem = IDACreate(ctx);
    if (!y || !yp || !A || !mem || N_VGetLength(y) != 1) return 3;
    N_VGetArrayPointer(y)[0] = 1.0;
    N_VGetArrayPointer(yp)[0] = -1.0;
    SUNLinearSolver LS = SUNLinSol_KLU(y, A, ctx);
    sunrealtype tret = 0.0;
    if (!LS || IDAInit(mem, res, 0.0, y, yp) || IDASStolerances(mem, 1e-8, 1e-12) || IDASetLinearSolver(mem, LS, A)
        || IDASetJacFn(mem, jac) || IDASetStopTime(mem, 1.0) || IDASolve(mem, 1.0, &tret, y, yp, IDA_NORMAL) < 0
        || tret != 1.0)
        return 4;
    double got = N_VGetArrayPointer(y)[0];
    IDAFree(&mem);
    SUNLinSolFree(LS);
    SUNMatDestroy(A);
    N_VDestroy(y);
    N_VDestroy(yp);
    SUNContext_Free(&ctx);
    return isfinite(got) && fabs(got - exp(-1.0)) < 1e-5 ? 0 : 5;
}
