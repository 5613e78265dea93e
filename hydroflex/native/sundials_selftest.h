/* The SUNDIALS self-test shared by the native driver (closed_loop.c, called through ctypes)
 * and the FMU export's probe of a SUNDIALS build (hydroflex/fmi/c/hf_sundials_selftest.c).
 * Include it once per program, after sundials_api.h and <math.h>. */
#ifndef HF_SUNDIALS_SELFTEST_H
#define HF_SUNDIALS_SELFTEST_H

/* A self-test of the SUNDIALS build this library links: IDAS with the sparse KLU solver on
 * y' = -y, y(0) = 1, from 0 to 1 at rtol 1e-8. Returns y(1) (exp(-1)), or NaN where a call
 * fails. A library built with other real or index types gives a wrong value or NaN. */
static int selftest_res(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr, void *ud) {
  (void)t; (void)ud;
  N_VGetArrayPointer(rr)[0] = N_VGetArrayPointer(yp)[0] + N_VGetArrayPointer(yy)[0];
  return 0;
}

static int selftest_jac(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector yp, N_Vector rr,
                        SUNMatrix J, void *ud, N_Vector t1, N_Vector t2, N_Vector t3) {
  (void)t; (void)yy; (void)yp; (void)rr; (void)ud; (void)t1; (void)t2; (void)t3;
  SUNSparseMatrix_IndexPointers(J)[0] = 0;
  SUNSparseMatrix_IndexPointers(J)[1] = 1;
  SUNSparseMatrix_IndexValues(J)[0] = 0;
  SUNSparseMatrix_Data(J)[0] = 1.0 + cj;
  return 0;
}

double hf_selftest(void) {
  double result = NAN;
  SUNContext ctx = NULL;
  if (SUNContext_Create(NULL, &ctx)) return NAN;
  N_Vector y = N_VNew_Serial(1, ctx), yp = N_VNew_Serial(1, ctx);
  SUNMatrix A = SUNSparseMatrix(1, 1, 1, CSC_MAT, ctx);
  SUNLinearSolver LS = NULL;
  void *mem = IDACreate(ctx);
  if (y && yp && A && mem && N_VGetLength(y) == 1) {
    N_VGetArrayPointer(y)[0] = 1.0;
    N_VGetArrayPointer(yp)[0] = -1.0;
    LS = SUNLinSol_KLU(y, A, ctx);
    sunrealtype tret = 0.0;
    if (LS && !IDAInit(mem, selftest_res, 0.0, y, yp) && !IDASStolerances(mem, 1e-8, 1e-12)
        && !IDASetLinearSolver(mem, LS, A) && !IDASetJacFn(mem, selftest_jac)
        && !IDASetStopTime(mem, 1.0) && IDASolve(mem, 1.0, &tret, y, yp, IDA_NORMAL) >= 0
        && tret == 1.0)
      result = N_VGetArrayPointer(y)[0];
  }
  if (mem) IDAFree(&mem);
  if (LS) SUNLinSolFree(LS);
  if (A) SUNMatDestroy(A);
  if (y) N_VDestroy(y);
  if (yp) N_VDestroy(yp);
  SUNContext_Free(&ctx);
  return result;
}

#endif
