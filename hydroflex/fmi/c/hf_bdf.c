/* hydroflex FMU core: the Co-Simulation solver on SUNDIALS IDAS (variable-order BDF, orders
 * 1-5, with the sparse KLU LU of the model's generated Jacobian), the choice of an export with
 * cs_solver="bdf" (hydroflex/fmi/export.py; the other choice is the embedded SDIRK4 of
 * hf_core.c, which needs no library).
 *
 * The DAE der(x) = ode(t, x, z, u, p), 0 = alg(t, x, z, u, p) is handed to IDA in scaled
 * variables y = [x; z] / nominal (as the native engine does, hydroflex/native/closed_loop.c):
 *     r = [yp_x - ode / nominal_x;  alg],   dr/dy + cj dr/dyp from the generated hf_jac,
 * with rtol = atol = the FMU tolerance: IDA's error weight rtol |x| + rtol nominal is the
 * SDIRK4's. The algebraic variables are left out of the error test (IDASetSuppressAlg), as in
 * the native engine; the stage Newton iteration solves them at every step.
 *
 * IDA keeps its order and step-size history across communication points: a doStep sets the
 * stop time t_comm + h (IDASetStopTime) and continues from where the last one stopped, with
 * the inputs set since held over the step (piecewise constant). IDA is (re)initialised, from
 * the FMU's x and z (z solved for the current inputs by hf_update) and der(x), only where the
 * state does not continue the last doStep: the first step, a changed time, state, parameter or
 * tolerance (fmi2SetReal of a state, setFMUState, reset, initialization mode) or a snapshot
 * taken since (getFMUState: so that a doStep after setFMUState repeats exactly the doStep
 * that followed the snapshot; a master that takes a snapshot at every step gets a restart at
 * every step). Everything lives in the instance (its own SUNContext), so instances are
 * independent and may run in separate threads.
 *
 * SUNDIALS (IDAS, KLU and their dependencies, >= 6.2) is linked statically into the model
 * library with its symbols hidden (hydroflex/fmi/static_libs.py): nothing of it is looked up
 * in the importer's process, which may hold another SUNDIALS.
 * SPDX-License-Identifier: MIT
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "hf_bdf_config.h"  /* HF_SUNDIALS_INDEX_BITS of the SUNDIALS linked (written by the export) */
#include "hf_core.h"
#include "sundials_api.h"   /* the SUNDIALS functions used (no SUNDIALS headers needed) */

int IDAGetCurrentOrder(void* ida_mem, int* kcur);  /* not in sundials_api.h */

#define NX (in->m->nx)
#define NZ (in->m->nz)
#define T (in->dyn[HF_D_T])
#define VALID (in->dyn[HF_D_VALID])

enum { BDF_MAX_STEPS = 1000000 };  /* internal steps of one doStep (the SDIRK4's MAX_STEPS) */

typedef struct {
    SUNContext ctx;
    void* mem;
    N_Vector yy, yp, id;
    SUNMatrix A;
    SUNLinearSolver LS;
    int n, nnz;                /* unknowns [x; z]; nonzeros of the Newton matrix */
    sunindextype *colptr, *row;  /* its pattern (CSC): the Jacobian's and the diagonal of the x block */
    int *map, *diag;           /* where jac nonzero k goes; where (i, i) is, i < nx */
    double *xz;                /* physical [x; z] of a residual / Jacobian call */
    double *x_at, *p_at;       /* the state and parameters where IDA stands (after its last doStep) */
    double t_at, tol_at;
    int ready;                 /* IDA stands at (t_at, x_at) and may continue */
    long restarts;
} HFBdf;

static int residual(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr, void* user_data) {
    HFInstance* in = user_data;
    HFBdf* B = in->cs;
    const double *y = N_VGetArrayPointer(yy), *dy = N_VGetArrayPointer(yp), *nom = in->nom;
    double* r = N_VGetArrayPointer(rr);
    double tt = t;
    for (int i = 0; i < B->n; i++) B->xz[i] = y[i] * nom[i];
    in->arg[0] = &tt; in->arg[1] = B->xz; in->arg[2] = B->xz + NX; in->arg[3] = in->u; in->arg[4] = in->p;
    in->res[0] = in->f; in->res[1] = r + NX; in->res[2] = NULL;
    if (in->m->fn[HF_DAE](in->arg, in->res, in->iw, in->w, 0)) return -1;
    for (int i = 0; i < NX; i++) r[i] = dy[i] - in->f[i] / nom[i];
    for (int i = 0; i < B->n; i++)
        if (!isfinite(r[i])) return 1;  /* recoverable: IDA retries with a smaller step */
    return 0;
}

static int jacobian(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector yp, N_Vector rr, SUNMatrix J,
                    void* user_data, N_Vector t1, N_Vector t2, N_Vector t3) {
    (void)yp; (void)rr; (void)t1; (void)t2; (void)t3;
    HFInstance* in = user_data;
    HFBdf* B = in->cs;
    const HFModel* m = in->m;
    const double *y = N_VGetArrayPointer(yy), *nom = in->nom;
    double tt = t;
    for (int i = 0; i < B->n; i++) B->xz[i] = y[i] * nom[i];
    in->arg[0] = &tt; in->arg[1] = B->xz; in->arg[2] = B->xz + NX; in->arg[3] = in->u; in->arg[4] = in->p;
    in->res[0] = in->jnz;
    if (m->fn[HF_JAC](in->arg, in->res, in->iw, in->w, 0)) return -1;
    /* IDA zeroes the whole sparse matrix, pattern included, before it asks for a Jacobian */
    sunindextype *colptr = SUNSparseMatrix_IndexPointers(J), *row = SUNSparseMatrix_IndexValues(J);
    double* a = SUNSparseMatrix_Data(J);
    memcpy(colptr, B->colptr, (size_t)(B->n + 1) * sizeof(sunindextype));
    memcpy(row, B->row, (size_t)B->nnz * sizeof(sunindextype));
    memset(a, 0, (size_t)B->nnz * sizeof(double));
    for (int j = 0; j < B->n; j++)
        for (int k = m->jac_colind[j]; k < m->jac_colind[j + 1]; k++) {
            int i = m->jac_row[k];
            double v = in->jnz[k] * nom[j];
            if (!isfinite(v)) return 1;
            a[B->map[k]] = i < NX ? -v / nom[i] : v;
        }
    for (int i = 0; i < NX; i++) a[B->diag[i]] += cj;
    return 0;
}

static void bdf_release(HFBdf* B) {
    if (B->mem) IDAFree(&B->mem);
    if (B->LS) SUNLinSolFree(B->LS);
    if (B->A) SUNMatDestroy(B->A);
    if (B->yy) N_VDestroy(B->yy);
    if (B->yp) N_VDestroy(B->yp);
    if (B->id) N_VDestroy(B->id);
    if (B->ctx) SUNContext_Free(&B->ctx);
    free(B->colptr); free(B->row); free(B->map); free(B->diag); free(B->xz); free(B->x_at); free(B->p_at);
    free(B);
}

void hf_bdf_free(HFInstance* in) {
    if (in->cs) bdf_release(in->cs);
    in->cs = NULL;
}

/* the pattern of dr/dy + cj dr/dyp: the Jacobian's (rows sorted in each column, as CasADi's)
 * merged with the diagonal of the x block */
static int bdf_pattern(HFInstance* in, HFBdf* B) {
    const HFModel* m = in->m;
    const int n = B->n;
    B->colptr = calloc((size_t)n + 1, sizeof(sunindextype));
    B->row = calloc((size_t)m->jac_nnz + NX + 1, sizeof(sunindextype));
    B->map = calloc((size_t)m->jac_nnz + 1, sizeof(int));
    B->diag = calloc((size_t)NX + 1, sizeof(int));
    if (!B->colptr || !B->row || !B->map || !B->diag) return 0;
    int nnz = 0;
    for (int j = 0; j < n; j++) {
        B->colptr[j] = nnz;
        int k = m->jac_colind[j], end = m->jac_colind[j + 1], diag = j < NX;
        while (k < end || diag) {
            int i = k < end ? m->jac_row[k] : n;
            if (diag && j <= i) {
                B->diag[j] = nnz;
                B->row[nnz] = j;
                diag = 0;
                if (i == j) B->map[k++] = nnz;
                nnz++;
            } else {
                B->map[k++] = nnz;
                B->row[nnz++] = i;
            }
        }
    }
    B->colptr[n] = nnz;
    B->nnz = nnz;
    return 1;
}

static HFBdf* bdf_new(HFInstance* in) {
    HFBdf* B = calloc(1, sizeof(HFBdf));
    if (!B) return NULL;
    B->n = NX + NZ;
    B->xz = calloc((size_t)B->n, sizeof(double));
    B->x_at = calloc((size_t)NX + 1, sizeof(double));
    B->p_at = calloc((size_t)in->m->np + 1, sizeof(double));
    if (!B->xz || !B->x_at || !B->p_at || !bdf_pattern(in, B) || SUNContext_Create(NULL, &B->ctx)) {
        bdf_release(B);
        return NULL;
    }
    B->yy = N_VNew_Serial(B->n, B->ctx);
    B->yp = N_VNew_Serial(B->n, B->ctx);
    B->id = N_VNew_Serial(B->n, B->ctx);
    B->A = SUNSparseMatrix(B->n, B->n, B->nnz, CSC_MAT, B->ctx);
    B->mem = IDACreate(B->ctx);
    if (!B->yy || !B->yp || !B->id || !B->A || !B->mem) {
        bdf_release(B);
        return NULL;
    }
    B->LS = SUNLinSol_KLU(B->yy, B->A, B->ctx);
    if (!B->LS) {
        bdf_release(B);
        return NULL;
    }
    double* id = N_VGetArrayPointer(B->id);
    for (int i = 0; i < B->n; i++) id[i] = i < NX;
    return B;
}

/* IDA from the FMU's current point: y = [x; z] / nominal, yp = [der(x) / nominal_x; 0] */
static int bdf_start(HFInstance* in, HFBdf* B, double rtol) {
    double *y = N_VGetArrayPointer(B->yy), *yp = N_VGetArrayPointer(B->yp);
    for (int i = 0; i < NX; i++) {
        y[i] = in->x[i] / in->nom[i];
        yp[i] = in->dx[i] / in->nom[i];
    }
    for (int i = 0; i < NZ; i++) {
        y[NX + i] = in->z[i] / in->nom[NX + i];
        yp[NX + i] = 0;
    }
    if (B->restarts++ == 0) {
        if (IDAInit(B->mem, residual, T, B->yy, B->yp) || IDASetUserData(B->mem, in) || IDASetId(B->mem, B->id) ||
            IDASetSuppressAlg(B->mem, SUNTRUE) || IDASetMaxNumSteps(B->mem, BDF_MAX_STEPS) ||
            IDASetLinearSolver(B->mem, B->LS, B->A) || IDASetJacFn(B->mem, jacobian))
            return 0;
        if (in->m->cs_dcj > 0 && IDASetDeltaCjLSetup) IDASetDeltaCjLSetup(B->mem, in->m->cs_dcj);
    } else if (IDAReInit(B->mem, T, B->yy, B->yp)) {
        return 0;
    }
    return !IDASStolerances(B->mem, rtol, rtol);
}

int hf_bdf_integrate(HFInstance* in, double t_comm, double H, double* last_time) {
    const double t_end = t_comm + H, rtol = in->dyn[HF_D_TOL];
    T = t_comm;
    *last_time = T;
    if (hf_update(in) != HF_OK) return HF_ERROR;  /* z for the inputs of this step, der(x) */
    HFBdf* B = in->cs;
    if (!B && !(B = in->cs = bdf_new(in))) {
        hf_log(in, HF_ERROR, "logStatusError", "doStep: out of memory for the IDAS solver");
        return HF_ERROR;
    }
    int restart = !B->ready || in->cs_restart || !(fabs(T - B->t_at) <= 1e-9 * fmax(1.0, fabs(T))) ||
                  rtol != B->tol_at || memcmp(B->x_at, in->x, NX * sizeof(double)) ||
                  memcmp(B->p_at, in->p, in->m->np * sizeof(double));
    long steps0 = 0, jacs0 = 0, res0 = 0;
    if (restart) {
        if (!bdf_start(in, B, rtol)) {
            B->ready = 0;
            hf_log(in, HF_ERROR, "logStatusError", "doStep: IDAS could not be initialised at t = %g", T);
            return HF_ERROR;
        }
        in->cs_restart = 0;
    } else {
        IDAGetNumSteps(B->mem, &steps0);
        IDAGetNumJacEvals(B->mem, &jacs0);
        IDAGetNumResEvals(B->mem, &res0);
    }
    B->ready = 0;
    sunrealtype tret = T;
    int flag = IDASetStopTime(B->mem, t_end);
    if (flag == 0) flag = IDASolve(B->mem, t_end, &tret, B->yy, B->yp, IDA_NORMAL);
    const double* y = N_VGetArrayPointer(B->yy);
    if (tret != T) {  /* where IDA stands: t_end, or its last successful step */
        for (int i = 0; i < NX; i++) in->x[i] = y[i] * in->nom[i];
        for (int i = 0; i < NZ; i++) in->z[i] = y[NX + i] * in->nom[NX + i];
        VALID = 0;
    }
    if (flag < 0) {
        T = tret;
        *last_time = T;
        hf_log(in, HF_DISCARD, "logStatusDiscard", "doStep: IDAS failed at t = %.17g (flag %d: %s)", (double)tret,
               flag, flag == -1 ? "too many steps" : flag == -3 ? "error test failed repeatedly"
               : flag == -4 ? "Newton iteration failed repeatedly" : "see the IDAS documentation");
        return hf_update(in) == HF_OK ? HF_DISCARD : HF_ERROR;
    }
    T = t_end;
    B->t_at = T;
    B->tol_at = rtol;
    memcpy(B->x_at, in->x, NX * sizeof(double));
    memcpy(B->p_at, in->p, in->m->np * sizeof(double));
    B->ready = 1;
    if (hf_update(in) != HF_OK) return HF_ERROR;  /* z polished, der(x) and y at the new point */
    *last_time = T;
    if (in->logging) {
        long steps = 0, jacs = 0, res = 0;
        int order = 0;
        IDAGetNumSteps(B->mem, &steps);
        IDAGetNumJacEvals(B->mem, &jacs);
        IDAGetNumResEvals(B->mem, &res);
        IDAGetCurrentOrder(B->mem, &order);
        hf_log(in, HF_OK, "logEvents", "doStep to t = %g (IDAS BDF%s): %ld internal steps, %ld residuals, %ld "
               "Jacobians, order %d", T, restart ? ", restarted" : "", steps - steps0, res - res0, jacs - jacs0, order);
    }
    return HF_OK;
}
