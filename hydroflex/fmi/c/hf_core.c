/* hydroflex FMU core: instance memory and the registry of live instances, Newton solve of the algebraic variables, directional
 * derivatives, FMU state snapshots, the samples of a sampled part (time events) and the embedded
 * stiff solver for Co-Simulation.
 * SPDX-License-Identifier: MIT
 */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hf_core.h"

#define NX (in->m->nx)
#define NZ (in->m->nz)
#define NU (in->m->nu)
#define NP (in->m->np)
#define NY (in->m->ny)
#define ND (in->m->nd)
#define NQ (in->m->nq)
#define NSG (in->m->ns)
#define VR_XD(m) (1 + 2 * (m)->nx + (m)->nz + (m)->nu + (m)->np + (m)->ny)  /* first discrete state */
#define T (in->dyn[HF_D_T])
#define VALID (in->dyn[HF_D_VALID])

enum { NEWTON_Z_MAX = 50, NEWTON_STAGE_MAX = 8, MAX_STEPS = 1000000 };
static const double NEWTON_Z_TOL = 1e-10;  /* relative step to (|z| + nominal) */
static const double KAPPA = 0.03;          /* stage Newton error, in units of the tolerance */

/* ---------------------------------------------------------------- registry of live objects
 * The standard leaves a call on a freed instance (or a second fmi2FreeInstance) undefined; a trusted
 * FMU refuses it. Every instance and every FMU state is entered here when it is created and removed
 * when it is freed, and each FMI function looks its instance up on entry without dereferencing it:
 * a stale, foreign or garbage pointer is refused with fmiError (nothing is logged: the logger lives
 * in the instance) instead of crashing the importer. An open-addressing hash set of pointers under
 * a spin lock (instances of one FMU may live in several threads). */

enum { OBJ_INSTANCE = 1, OBJ_STATE = 2 };
typedef struct { const void* key; int kind; } Slot;  /* key NULL: empty, TOMB: removed */
static const char tomb_mark;
#define TOMB ((const void*)&tomb_mark)
static Slot* reg;
static size_t reg_cap, reg_live, reg_used;  /* slots; live keys; live + removed */

#if defined(__GNUC__) || defined(__clang__)
static volatile char reg_flag;
static void reg_lock(void) { while (__atomic_test_and_set(&reg_flag, __ATOMIC_ACQUIRE)) {} }
static void reg_unlock(void) { __atomic_clear(&reg_flag, __ATOMIC_RELEASE); }
#elif defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L && !defined(__STDC_NO_ATOMICS__)
#include <stdatomic.h>
static atomic_flag reg_flag = ATOMIC_FLAG_INIT;
static void reg_lock(void) { while (atomic_flag_test_and_set_explicit(&reg_flag, memory_order_acquire)) {} }
static void reg_unlock(void) { atomic_flag_clear_explicit(&reg_flag, memory_order_release); }
#else  /* no atomics: instances of this build must not be created or freed from several threads at once */
static void reg_lock(void) {}
static void reg_unlock(void) {}
#endif

static size_t reg_hash(const void* p, size_t cap) {
    uint64_t h = (uint64_t)(uintptr_t)p * 0x9E3779B97F4A7C15ULL;
    return (size_t)(h >> 17) & (cap - 1);
}

/* the slot of p, or of the first empty slot of its probe sequence (cap > 0, at least one empty) */
static Slot* reg_find(const void* p) {
    for (size_t i = reg_hash(p, reg_cap);; i = (i + 1) & (reg_cap - 1))
        if (reg[i].key == p || reg[i].key == NULL) return &reg[i];
}

static int reg_add(const void* p, int kind) {
    int ok = 1;
    reg_lock();
    if (2 * (reg_used + 1) > reg_cap) {  /* rehash, dropping the removed slots */
        size_t cap = reg_cap ? reg_cap : 16;
        while (2 * (reg_live + 1) > cap / 2) cap *= 2;
        Slot* old = reg;
        size_t old_cap = reg_cap;
        reg = calloc(cap, sizeof(Slot));
        if (!reg) {
            reg = old;
            ok = 0;
        } else {
            reg_cap = cap;
            reg_used = reg_live;
            for (size_t i = 0; i < old_cap; i++)
                if (old[i].key && old[i].key != TOMB) *reg_find(old[i].key) = old[i];
            free(old);
        }
    }
    if (ok) {
        Slot* s = reg_find(p);
        if (!s->key) {
            s->key = p;
            s->kind = kind;
            reg_live++;
            reg_used++;
        }
    }
    reg_unlock();
    return ok;
}

static int reg_has(const void* p, int kind) {
    if (!p) return 0;
    reg_lock();
    int found = reg_cap && reg_find(p)->key == p && reg_find(p)->kind == kind;
    reg_unlock();
    return found;
}

/* remove p; 1 if it was there */
static int reg_remove(const void* p, int kind) {
    if (!p) return 0;
    reg_lock();
    Slot* s = reg_cap ? reg_find(p) : NULL;
    int found = s && s->key == p && s->kind == kind;
    if (found) {
        s->key = TOMB;
        reg_live--;
    }
    if (found && reg_live == 0) {  /* nothing alive: give the table back (no leak at dlclose) */
        free(reg);
        reg = NULL;
        reg_cap = reg_used = 0;
    }
    reg_unlock();
    return found;
}

int hf_live(const void* inst) { return reg_has(inst, OBJ_INSTANCE); }

/* ---------------------------------------------------------------- allocation, logging */

static void* zalloc(size_t n, size_t size) { return calloc(n ? n : 1, size); }
static int preview(HFInstance* in);

static void set_start(HFInstance* in) {
    const HFModel* m = in->m;
    memset(in->dyn, 0, in->ndyn * sizeof(double));
    in->dyn[HF_D_TOL] = m->tolerance;
    memcpy(in->x, m->start + 1, NX * sizeof(double));
    memcpy(in->z, m->start + 1 + 2 * NX, (NZ + NU + NP) * sizeof(double));  /* z, u, p contiguous */
    memcpy(in->xd, m->start + VR_XD(m), ND * sizeof(double));
}

HFInstance* hf_new(const HFModel* m, const char* name, HFKind kind, int logging, hf_log_fn log, void* env) {
    HFInstance* in = zalloc(1, sizeof(HFInstance));
    if (!in) return NULL;
    in->m = m; in->kind = kind; in->logging = logging; in->log = log; in->env = env;
    int n = m->nx + m->nz;
    hf_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0;
    for (int k = 0; k < HF_NFUN; k++) {
        hf_int a, r, i, w;
        m->work[k](&a, &r, &i, &w);
        if (a > sz_arg) sz_arg = a;
        if (r > sz_res) sz_res = r;
        if (i > sz_iw) sz_iw = i;
        if (w > sz_w) sz_w = w;
    }
    in->ndyn = HF_D_HEADER + 2 * m->nx + m->nz + m->nu + m->np + m->ny + m->nd + m->nq + m->ns;
    in->name = zalloc(strlen(name) + 1, 1);
    in->dyn = zalloc(in->ndyn, sizeof(double));
    in->arg = zalloc((size_t)sz_arg, sizeof(double*));
    in->res = zalloc((size_t)sz_res, sizeof(double*));
    in->iw = zalloc((size_t)sz_iw, sizeof(hf_int));
    in->w = zalloc((size_t)sz_w, sizeof(double));
    in->f = zalloc(m->nx, sizeof(double));
    in->g = zalloc(m->nz, sizeof(double));
    in->jac = zalloc((size_t)n * n, sizeof(double));
    in->jnz = zalloc(m->jac_nnz > m->jacz_nnz ? (size_t)m->jac_nnz : (size_t)m->jacz_nnz + 1, sizeof(double));
    in->lz = zalloc((size_t)m->nz * m->nz, sizeof(double));
    in->rz = zalloc(m->nz, sizeof(double));
    in->pz = zalloc(m->nz, sizeof(int));
    in->lsp = zalloc(2 * (size_t)n * n + 2 * (size_t)n + 2, sizeof(int));
    in->lu = zalloc((size_t)n * n, sizeof(double));
    in->piv = zalloc(n, sizeof(int));
    in->seed = zalloc(n + m->nu + m->np, sizeof(double));
    in->sens = zalloc(n + m->ny, sizeof(double));
    in->sol = zalloc(n, sizeof(double));
    in->K = zalloc(5 * (size_t)m->nx, sizeof(double));
    in->X0 = zalloc(n, sizeof(double));
    in->base = zalloc(m->nx, sizeof(double));
    in->err = zalloc(n, sizeof(double));
    in->nom = zalloc(n, sizeof(double));
    in->rs = zalloc(n > 0 ? n : 1, sizeof(double));
    in->xdn = zalloc(m->nd, sizeof(double));
    if (m->n_init > 0) {  /* hf_initialize: r, r trial, row scales | w, w trial, g, h, x_entry | J | M, b | nonzeros */
        size_t nr = (size_t)m->n_init, nw = (size_t)n;
        in->ini = zalloc(3 * nr + 5 * nw + nr * nw + (nr + nw) * (nw + 1) + (size_t)m->init_nnz + 1, sizeof(double));
    }
    if ((m->n_init > 0 && !in->ini) || !in->xdn || !in->nom || !in->rs || !in->name || !in->dyn || !in->arg || !in->res || !in->iw || !in->w || !in->f || !in->g || !in->jac || !in->jnz || !in->lz || !in->rz || !in->pz || !in->lsp ||
        !in->lu || !in->piv || !in->seed || !in->sens || !in->sol || !in->K || !in->X0 || !in->base || !in->err) {
        hf_free(in);
        return NULL;
    }
    strcpy(in->name, name);
    memcpy(in->nom, m->nominal + 1, m->nx * sizeof(double));
    memcpy(in->nom + m->nx, m->nominal + 1 + 2 * m->nx, m->nz * sizeof(double));
    in->x = in->dyn + HF_D_HEADER;
    in->z = in->x + m->nx;
    in->u = in->z + m->nz;
    in->p = in->u + m->nu;
    in->dx = in->p + m->np;
    in->y = in->dx + m->nx;
    in->xd = in->y + m->ny;
    in->yd = in->xd + m->nd;
    in->sd = in->yd + m->nq;
    set_start(in);
    in->modes = ~0;
    if (!reg_add(in, OBJ_INSTANCE)) {
        hf_free(in);
        return NULL;
    }
    return in;
}

void hf_free(HFInstance* in) {
    if (!in) return;
    reg_remove(in, OBJ_INSTANCE);
    if (in->cs && in->m->cs_free) in->m->cs_free(in);
    void* blocks[] = {in->name, in->dyn, in->arg, in->res, in->iw, in->w, in->f, in->g, in->jac, in->jnz, in->lu,
                      in->piv, in->seed, in->sens, in->sol, in->K, in->X0, in->base, in->err, in->nom, in->rs,
                      in->xdn, in->ini, in->lz, in->rz, in->pz, in->lsp};
    for (size_t k = 0; k < sizeof(blocks) / sizeof(blocks[0]); k++) free(blocks[k]);
    free(in);
}

void hf_reset(HFInstance* in) {
    set_start(in);
    in->cs_restart = 1;
}

void hf_log(HFInstance* in, int status, const char* category, const char* fmt, ...) {
    if (!in->log || (status == HF_OK && !in->logging)) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(in->msg, sizeof(in->msg), fmt, ap);
    va_end(ap);
    in->log(in, status, category, in->msg);
}

static void log_error(HFInstance* in, const char* fmt, ...) {
    if (!in->log) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(in->msg, sizeof(in->msg), fmt, ap);
    va_end(ap);
    in->log(in, HF_ERROR, "logStatusError", in->msg);
}

int hf_class(const HFModel* m, unsigned vr, int* index) {
    const int sizes[] = {1, m->nx, m->nx, m->nz, m->nu, m->np, m->ny, m->nd, m->nq, m->ns};
    const int classes[] = {HF_TIME, HF_X, HF_DX, HF_Z, HF_U, HF_P, HF_Y, HF_XD, HF_YD, HF_SD};
    unsigned first = 0;
    for (int k = 0; k < 10; k++) {
        if (vr < first + (unsigned)sizes[k]) {
            *index = (int)(vr - first);
            return classes[k];
        }
        first += (unsigned)sizes[k];
    }
    return 0;
}

/* ---------------------------------------------------------------- dense linear algebra */

/* LU with partial pivoting of the equilibrated column-major n x n matrix diag(rs) A diag(cs):
 * columns scaled by the nominals cs (the unknowns' scale), rows then by their largest entry
 * (rs, returned); without it the loaders' force and acceleration columns, 1e6 apart, made an
 * exact zero pivot.  Returns 0 or 1 + the singular column. */
static int lu_factor(int n, double* A, int* piv, double* rs, const double* cs) {
    for (int i = 0; i < n; i++) rs[i] = 0;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            A[i + j * n] *= cs[j];
            if (fabs(A[i + j * n]) > rs[i]) rs[i] = fabs(A[i + j * n]);
        }
    for (int i = 0; i < n; i++) rs[i] = rs[i] > 0 && isfinite(rs[i]) ? 1 / rs[i] : 1;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) A[i + j * n] *= rs[i];
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i + k * n]) > fabs(A[p + k * n])) p = i;
        piv[k] = p;
        double d = A[p + k * n];
        if (!(fabs(d) > 0) || !isfinite(d)) return k + 1;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double tmp = A[k + j * n]; A[k + j * n] = A[p + j * n]; A[p + j * n] = tmp;
            }
        int nr = 0;  /* the rows of the nonzero multipliers of column k (in piv[k+1..]: free until then) */
        for (int i = k + 1; i < n; i++)
            if ((A[i + k * n] /= d) != 0) piv[n - 1 - nr++] = i;
        for (int j = k + 1; j < n; j++) {
            double a = A[k + j * n];
            if (a != 0)
                for (int r = 0; r < nr; r++) {
                    int i = piv[n - 1 - r];
                    A[i + j * n] -= A[i + k * n] * a;
                }
        }
    }
    return 0;
}

/* the nonzeros of the factors of lu_factor, by column (CCS): the strict lower part L in
 * ptr[0..n] / idx, the strict upper part U in ptr[n+1..2n+1] / idx + n*n (the models' Newton
 * matrices are sparse: on the eliminated loaders L and U keep about a third of the entries) */
static void lu_pattern(int n, const double* A, int* ptr, int* idx) {
    int *lp = ptr, *up = ptr + n + 1, *li = idx, *ui = idx + (size_t)n * n, nl = 0, nu = 0;
    for (int k = 0; k < n; k++) {
        lp[k] = nl;
        up[k] = nu;
        for (int i = 0; i < k; i++)
            if (A[i + k * n] != 0) ui[nu++] = i;
        for (int i = k + 1; i < n; i++)
            if (A[i + k * n] != 0) li[nl++] = i;
    }
    lp[n] = nl;
    up[n] = nu;
}

/* solve A y = b with the factors of lu_factor (same rs, cs); b is overwritten by y */
static void lu_solve(int n, const double* A, const int* piv, const double* rs, const double* cs, double* b) {
    for (int i = 0; i < n; i++) b[i] *= rs[i];
    /* lu_factor swaps whole rows (the multipliers too), as LAPACK does: permute first */
    for (int k = 0; k < n; k++) {
        double tmp = b[k]; b[k] = b[piv[k]]; b[piv[k]] = tmp;
    }
    for (int k = 0; k < n; k++)
        for (int i = k + 1; i < n; i++) b[i] -= A[i + k * n] * b[k];
    for (int k = n - 1; k >= 0; k--) {
        b[k] /= A[k + k * n];
        for (int i = 0; i < k; i++) b[i] -= A[i + k * n] * b[k];
    }
    for (int i = 0; i < n; i++) b[i] *= cs[i];
}

/* lu_solve with the nonzero pattern of the factors from lu_pattern: the same result, the zeros skipped */
static void lu_solve_sparse(int n, const double* A, const int* piv, const double* rs, const double* cs, const int* ptr,
                            const int* idx, double* b) {
    const int *lp = ptr, *up = ptr + n + 1, *li = idx, *ui = idx + (size_t)n * n;
    for (int i = 0; i < n; i++) b[i] *= rs[i];
    for (int k = 0; k < n; k++) {
        double tmp = b[k]; b[k] = b[piv[k]]; b[piv[k]] = tmp;
    }
    for (int k = 0; k < n; k++) {
        double bk = b[k];
        if (bk != 0)
            for (int r = lp[k]; r < lp[k + 1]; r++) b[li[r]] -= A[li[r] + k * n] * bk;
    }
    for (int k = n - 1; k >= 0; k--) {
        double bk = b[k] /= A[k + k * n];
        if (bk != 0)
            for (int r = up[k]; r < up[k + 1]; r++) b[ui[r]] -= A[ui[r] + k * n] * bk;
    }
    for (int i = 0; i < n; i++) b[i] *= cs[i];
}

static int all_finite(const double* v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---------------------------------------------------------------- model evaluation */

static int eval_dae(HFInstance* in, double t, const double* x, const double* z, double* ode, double* alg,
                    double* out) {
    in->arg[0] = &t; in->arg[1] = x; in->arg[2] = z; in->arg[3] = in->u; in->arg[4] = in->p;
    in->res[0] = ode; in->res[1] = alg; in->res[2] = out;
    if (in->m->fn[HF_DAE](in->arg, in->res, in->iw, in->w, 0)) return 0;
    return all_finite(ode, NX) && (!alg || all_finite(alg, NZ)) && (!out || all_finite(out, NY));
}

static int eval_jac(HFInstance* in, double t, const double* x, const double* z) {
    in->arg[0] = &t; in->arg[1] = x; in->arg[2] = z; in->arg[3] = in->u; in->arg[4] = in->p;
    in->res[0] = in->jnz;
    int n = NX + NZ;
    const HFModel* m = in->m;
    if (in->m->fn[HF_JAC](in->arg, in->res, in->iw, in->w, 0) || !all_finite(in->jnz, m->jac_nnz))
        return 0;
    memset(in->jac, 0, (size_t)n * n * sizeof(double));
    for (int j = 0; j < n; j++)
        for (int k = m->jac_colind[j]; k < m->jac_colind[j + 1]; k++)
            in->jac[m->jac_row[k] + (size_t)j * n] = in->jnz[k];
    return 1;
}

/* factor d(alg)/dz at (T, x, z) into in->lz (its own generated function: the whole Jacobian of an
 * eliminated loader is over a thousand times the work of this block) */
static int factor_gz(HFInstance* in) {
    const HFModel* m = in->m;
    double t = T;
    in->arg[0] = &t; in->arg[1] = in->x; in->arg[2] = in->z; in->arg[3] = in->u; in->arg[4] = in->p;
    in->res[0] = in->jnz;
    if (m->fn[HF_JAC_Z](in->arg, in->res, in->iw, in->w, 0) || !all_finite(in->jnz, m->jacz_nnz)) {
        log_error(in, "non-finite Jacobian of the model at t = %g", T);
        return 0;
    }
    memset(in->lz, 0, (size_t)NZ * NZ * sizeof(double));
    for (int j = 0; j < NZ; j++)
        for (int k = m->jacz_colind[j]; k < m->jacz_colind[j + 1]; k++) in->lz[m->jacz_row[k] + j * NZ] = in->jnz[k];
    int k = lu_factor(NZ, in->lz, in->pz, in->rz, in->nom + NX);
    if (k) {
        log_error(in, "d(alg)/dz is singular at t = %g (column of %s)", T, in->m->names[1 + 2 * NX + k - 1]);
        return 0;
    }
    return 1;
}

static double norm2(const double* v, int n) {
    double s = 0;
    for (int i = 0; i < n; i++) s += v[i] * v[i];
    return sqrt(s);
}

/* alg(T, x, z) alone into g; 0 if it is not finite */
static int eval_alg(HFInstance* in, const double* z, double* g) {
    double t = T;
    in->arg[0] = &t; in->arg[1] = in->x; in->arg[2] = z; in->arg[3] = in->u; in->arg[4] = in->p;
    in->res[0] = g;
    return !in->m->fn[HF_ALG](in->arg, in->res, in->iw, in->w, 0) && all_finite(g, NZ);
}

/* Newton with backtracking for 0 = alg(t, x, z, u, p), starting from the current z, on alg alone
 * (on an eliminated loader a fiftieth of the whole model); then der(x) and y evaluated at the
 * solution */
static int solve_z(HFInstance* in) {
    const double* nom = in->m->nominal + 1 + 2 * NX;
    int converged = NZ == 0;
    if (!converged && !eval_alg(in, in->z, in->g)) {
        log_error(in, "the model evaluates to NaN or Inf at t = %g", T);
        return HF_ERROR;
    }
    for (int it = 0; it < NEWTON_Z_MAX && !converged; it++) {
        double r0 = norm2(in->g, NZ);
        if (r0 == 0) break;
        if (!factor_gz(in)) return HF_ERROR;
        for (int i = 0; i < NZ; i++) in->sol[i] = -in->g[i];
        lu_solve(NZ, in->lz, in->pz, in->rz, in->nom + NX, in->sol);
        double lambda = 1, r1 = INFINITY, *zt = in->X0;
        for (int ls = 0; ls <= 10; ls++, lambda *= 0.5) {
            r1 = INFINITY;
            for (int i = 0; i < NZ; i++) zt[i] = in->z[i] + lambda * in->sol[i];
            if (eval_alg(in, zt, in->g) && (r1 = norm2(in->g, NZ)) <= (1 - 1e-4 * lambda) * r0) break;
        }
        if (!isfinite(r1)) {
            eval_alg(in, in->z, in->g);
            break;
        }
        double step = 0;
        for (int i = 0; i < NZ; i++) {
            double s = fabs(zt[i] - in->z[i]) / (fabs(zt[i]) + nom[i]);
            if (s > step) step = s;
        }
        memcpy(in->z, zt, NZ * sizeof(double));
        converged = step <= NEWTON_Z_TOL;
    }
    if (NZ > 0 && !converged && norm2(in->g, NZ) != 0) {
        log_error(in, "Newton iteration for the algebraic variables did not converge at t = %g (|alg| = %g)", T,
                  norm2(in->g, NZ));
        return HF_ERROR;
    }
    if (!eval_dae(in, T, in->x, in->z, in->dx, in->g, in->y)) {
        log_error(in, "the model evaluates to NaN or Inf at t = %g", T);
        return HF_ERROR;
    }
    return HF_OK;
}

int hf_update(HFInstance* in) {
    if (VALID) return HF_OK;
    int status = solve_z(in);
    if (status == HF_OK) VALID = 1;
    return status;
}

/* ---------------------------------------------------------------- initialization
 * The model's initialization (steady state or given start values, see hydroflex/fmi/initialization.py)
 * solved for the parameters and inputs set before and in initialization mode: minimise
 * 0.5 |D r(v)|^2 over v = [x; z] by Levenberg-Marquardt (Madsen, Nielsen & Tingleff, "Methods for
 * non-linear least squares problems", 2004, algorithm 3.16) in the variables scaled by their
 * nominals, the rows scaled (D) by their largest entry at the start, as hydroflex.initialize does.
 * The steps lie in the row space of the Jacobian: a direction the equations leave free keeps its
 * value on entry.
 *
 * Each step solves min |[Js; sqrt(mu) I] h + [D r; 0]| by Householder QR, not the normal equations
 * (Js' Js + mu I) h = -Js' D r: those square the condition number of Js (1e7 and more for a loader,
 * whose soft tyres and stiff boom segments share one equilibrium), so their steps lose the weak
 * directions and the iteration crawls along them. The stopping rule is the native solver's
 * (hydroflex.initialize: max |D r| <= 1e-11, its polish tolerance tol * 1e-3 at tol = 1e-8), then
 * up to INIT_POLISH further steps while each still cuts 0.5 |D r|^2 by 4x: the residual is then at
 * the round-off floor of the equations, as the native Gauss-Newton polish leaves it. */

enum { INIT_MAX_IT = 200, INIT_POLISH = 3 };
static const double INIT_TOL = 1e-11;  /* max |D r|: consistent to 1e-11 of each row's scale */

static int eval_init(HFInstance* in, const double* v, double* r, double* J, double* jnz) {
    const HFModel* m = in->m;
    const int nr = m->n_init, n = NX + NZ;
    double t = T, *xe = in->ini + 3 * nr + 4 * n;
    in->arg[0] = &t; in->arg[1] = v; in->arg[2] = v + NX; in->arg[3] = in->u; in->arg[4] = in->p; in->arg[5] = xe;
    in->res[0] = r;
    if (m->fn[HF_INIT](in->arg, in->res, in->iw, in->w, 0) || !all_finite(r, nr)) return 0;
    if (!J) return 1;
    in->res[0] = jnz;
    if (m->fn[HF_INIT_JAC](in->arg, in->res, in->iw, in->w, 0) || !all_finite(jnz, m->init_nnz)) return 0;
    memset(J, 0, (size_t)nr * n * sizeof(double));
    for (int j = 0; j < n; j++)
        for (int k = m->init_colind[j]; k < m->init_colind[j + 1]; k++) J[m->init_row[k] + j * nr] = jnz[k];
    return 1;
}

/* min |M h - b| for the mr x n column-major M (mr >= n) by Householder QR in place: h in b[0..n);
 * 0 if M is numerically rank deficient */
static int qr_solve(int mr, int n, double* M, double* b) {
    double rmax = 0;
    for (int j = 0; j < n; j++) {
        double* c = M + (size_t)j * mr;
        double nrm = 0;
        for (int i = j; i < mr; i++) nrm += c[i] * c[i];
        nrm = sqrt(nrm);
        if (!(nrm > 0) || !isfinite(nrm)) return 0;
        double alpha = c[j] > 0 ? -nrm : nrm, vtv = 2 * nrm * (nrm + fabs(c[j]));
        c[j] -= alpha;      /* v = c[j..mr): H = I - 2 v v' / v'v maps the column onto alpha e_j */
        for (int k = j + 1; k <= n; k++) {
            double* d = k < n ? M + (size_t)k * mr : b;
            double s = 0;
            for (int i = j; i < mr; i++) s += c[i] * d[i];
            s *= 2 / vtv;
            for (int i = j; i < mr; i++) d[i] -= s * c[i];
        }
        c[j] = alpha;       /* R's diagonal */
        rmax = fmax(rmax, fabs(alpha));
    }
    for (int i = n - 1; i >= 0; i--) {
        double d = M[i + (size_t)i * mr];
        if (!(fabs(d) > 1e-14 * rmax)) return 0;
        for (int k = i + 1; k < n; k++) b[i] -= M[i + (size_t)k * mr] * b[k];
        b[i] /= d;
    }
    return 1;
}

static double scaled_max(const double* r, const double* rs, int nr, int* worst) {
    double mx = 0;
    *worst = 0;
    for (int i = 0; i < nr; i++)
        if (fabs(rs[i] * r[i]) > mx) {
            mx = fabs(rs[i] * r[i]);
            *worst = i;
        }
    return mx;
}

int hf_initialize(HFInstance* in) {
    const HFModel* m = in->m;
    const int nr = m->n_init, n = NX + NZ, mr = nr + n;
    if (nr == 0 || n == 0) return HF_OK;
    double *r = in->ini, *rt = r + nr, *rs = rt + nr, *v = rs + nr, *vt = v + n, *g = vt + n, *h = g + n;
    double *xe = h + n, *J = xe + n, *M = J + (size_t)nr * n, *b = M + (size_t)mr * n, *jnz = b + mr;
    const double* nom = in->nom;
    memcpy(v, in->x, NX * sizeof(double));
    memcpy(v + NX, in->z, NZ * sizeof(double));
    memcpy(xe, in->x, NX * sizeof(double));
    if (!eval_init(in, v, r, J, jnz)) {
        log_error(in, "initialization (%s): the equations are not finite at the start values (t = %g); set start "
                  "values nearer to the solution", m->init_mode, T);
        return HF_ERROR;
    }
    for (int i = 0; i < nr; i++) {
        double mx = 0;
        for (int j = 0; j < n; j++) mx = fmax(mx, fabs(J[i + j * nr] * nom[j]));
        rs[i] = mx > 1e-12 && isfinite(mx) ? 1 / mx : 1e12;
    }
    int worst, it = 0, polish = 0;
    double res = scaled_max(r, rs, nr, &worst), F = 0, mu = -1, nu = 2, mu_min = 0;
    for (int i = 0; i < nr; i++) F += 0.5 * (rs[i] * r[i]) * (rs[i] * r[i]);
    for (; it < INIT_MAX_IT && (res > INIT_TOL || polish < INIT_POLISH) && F > 0; it++) {
        /* g = Js' D r with Js = D J diag(nom); the largest diagonal of Js' Js for the first mu */
        double dmax = 0;
        for (int j = 0; j < n; j++) {
            double acc = 0, diag = 0;
            for (int i = 0; i < nr; i++) {
                double e = rs[i] * J[i + j * nr] * nom[j];
                acc += e * rs[i] * r[i];
                diag += e * e;
            }
            g[j] = acc;
            dmax = fmax(dmax, diag);
        }
        if (mu < 0) {
            mu = 1e-3 * (dmax > 0 ? dmax : 1);
            mu_min = 1e-24 * (dmax > 0 ? dmax : 1);   /* sqrt: 1e-12 of the scaled Jacobian's size */
        }
        int accepted = 0;
        double Fold = F;
        while (!accepted) {
            if (!(mu < 1e30)) goto fail;
            mu = fmax(mu, mu_min);
            /* [Js; sqrt(mu) I] h = [-D r; 0] in the least-squares sense */
            memset(M, 0, (size_t)mr * n * sizeof(double));
            for (int j = 0; j < n; j++) {
                for (int i = 0; i < nr; i++) M[i + (size_t)j * mr] = rs[i] * J[i + j * nr] * nom[j];
                M[nr + j + (size_t)j * mr] = sqrt(mu);
            }
            for (int i = 0; i < nr; i++) b[i] = -rs[i] * r[i];
            for (int j = 0; j < n; j++) b[nr + j] = 0;
            if (!qr_solve(mr, n, M, b)) {
                mu *= nu;
                nu *= 2;
                continue;
            }
            memcpy(h, b, n * sizeof(double));
            double pred = 0, hn = 0, vn = 0;
            for (int j = 0; j < n; j++) {
                pred += 0.5 * h[j] * (mu * h[j] - g[j]);
                vt[j] = v[j] + nom[j] * h[j];
                hn += h[j] * h[j];
                vn += (v[j] / nom[j]) * (v[j] / nom[j]);
            }
            if (sqrt(hn) <= 1e-15 * (sqrt(vn) + 1e-15)) {   /* no progress possible */
                if (res <= INIT_TOL) goto done;
                goto fail;
            }
            double Ft = INFINITY;
            if (eval_init(in, vt, rt, NULL, NULL)) {
                Ft = 0;
                for (int i = 0; i < nr; i++) Ft += 0.5 * (rs[i] * rt[i]) * (rs[i] * rt[i]);
            }
            double rho = pred > 0 && isfinite(Ft) ? (F - Ft) / pred : -1;
            if (rho > 0) {
                accepted = 1;
                memcpy(v, vt, n * sizeof(double));
                F = Ft;
                double c = 2 * rho - 1;
                mu *= fmax(1.0 / 3, 1 - c * c * c);
                nu = 2;
            } else if (res <= INIT_TOL) {
                goto done;              /* converged; a further step no longer lowers the residual */
            } else {
                mu *= nu;
                nu *= 2;
            }
        }
        if (!eval_init(in, v, r, J, jnz)) goto fail;
        double before = res;
        res = scaled_max(r, rs, nr, &worst);
        if (before <= INIT_TOL && !(F < 0.25 * Fold)) break;   /* at the round-off floor */
        if (res <= INIT_TOL) polish++;
    }
    if (res > INIT_TOL) goto fail;
done:
    eval_init(in, v, r, NULL, NULL);
    res = scaled_max(r, rs, nr, &worst);
    for (int j = 0; j < n; j++) {  /* a solution outside the declared bounds is not a physical start */
        unsigned vr = j < NX ? 1 + (unsigned)j : 1 + 2 * (unsigned)NX + (unsigned)(j - NX);
        if (v[j] < m->min[vr] || v[j] > m->max[vr]) {
            log_error(in, "initialization (%s) found no consistent initial point for the parameters and inputs set "
                      "(t = %g): the solution has %s = %g outside its bounds [%g, %g]; check the parameters", m->init_mode,
                      T, m->names[vr], v[j], m->min[vr], m->max[vr]);
            return HF_ERROR;
        }
    }
    memcpy(in->x, v, NX * sizeof(double));
    memcpy(in->z, v + NX, NZ * sizeof(double));
    VALID = 0;
    in->cs_restart = 1;
    hf_log(in, HF_OK, "logEvents", "initialization (%s) solved at t = %g in %d iterations (max scaled residual %g)",
           m->init_mode, T, it, res);
    return HF_OK;
fail:
    eval_init(in, v, r, NULL, NULL);
    res = scaled_max(r, rs, nr, &worst);
    log_error(in, "initialization (%s) found no consistent initial point for the parameters and inputs set (t = %g): "
              "after %d iterations the equation %s stays violated (scaled residual %g); set start values of the "
              "states nearer to the solution, or check the parameters", m->init_mode, T, it, m->init_labels[worst], res);
    return HF_ERROR;
}

/* ---------------------------------------------------------------- get / set */

static const char* class_name(int cls) {
    switch (cls) {
        case HF_TIME: return "the independent variable";
        case HF_X: return "a state";
        case HF_DX: return "a derivative";
        case HF_Z: return "an algebraic variable";
        case HF_U: return "an input";
        case HF_P: return "a parameter";
        case HF_XD: return "a discrete state";
        case HF_YD: return "a discrete output";
        case HF_SD: return "a discrete signal";
        default: return "an output";
    }
}

int hf_get(HFInstance* in, const unsigned* vr, size_t n, double* values) {
    int idx, need = 0;
    for (size_t k = 0; k < n; k++) {
        int cls = hf_class(in->m, vr[k], &idx);
        if (!cls) {
            log_error(in, "invalid value reference %u", vr[k]);
            return HF_ERROR;
        }
        need |= cls & (HF_DX | HF_Z | HF_Y | HF_YD | HF_SD);
    }
    if ((need & (HF_DX | HF_Z | HF_Y)) && hf_update(in) != HF_OK) return HF_ERROR;
    /* before the first sample, the discrete outputs are those the first sample will give with the
     * present inputs and parameters (so that they are defined in Initialization Mode) */
    if ((need & (HF_YD | HF_SD)) && in->dyn[HF_D_TICKS] == 0 && preview(in) != HF_OK) return HF_ERROR;
    for (size_t k = 0; k < n; k++) {
        int cls = hf_class(in->m, vr[k], &idx);
        const double* src = cls == HF_TIME ? &T : cls == HF_X ? in->x : cls == HF_DX ? in->dx : cls == HF_Z ? in->z
                          : cls == HF_U ? in->u : cls == HF_P ? in->p : cls == HF_Y ? in->y : cls == HF_XD ? in->xd
                          : cls == HF_YD ? in->yd : in->sd;
        values[k] = src[idx];
    }
    return HF_OK;
}

int hf_set(HFInstance* in, const unsigned* vr, size_t n, const double* values, int settable, const char* where) {
    const HFModel* m = in->m;
    int idx;
    for (size_t k = 0; k < n; k++) {
        int cls = hf_class(m, vr[k], &idx);
        if (!cls) {
            log_error(in, "invalid value reference %u", vr[k]);
            return HF_ERROR;
        }
        const char* name = m->names[vr[k]];
        if (!(cls & settable)) {
            log_error(in, "%s (value reference %u) is %s and cannot be set %s", name, vr[k], class_name(cls), where);
            return HF_ERROR;
        }
        double v = values[k];
        if (!isfinite(v)) {
            log_error(in, "%s (value reference %u): value %g is not finite", name, vr[k], v);
            return HF_ERROR;
        }
        if (v < m->min[vr[k]] || v > m->max[vr[k]]) {
            log_error(in, "%s (value reference %u): value %g is outside its bounds [%g, %g]", name, vr[k], v,
                      m->min[vr[k]], m->max[vr[k]]);
            return HF_ERROR;
        }
    }
    for (size_t k = 0; k < n; k++) {
        int cls = hf_class(m, vr[k], &idx);
        double* dst = cls == HF_X ? in->x : cls == HF_Z ? in->z : cls == HF_U ? in->u : cls == HF_XD ? in->xd : in->p;
        if (dst[idx] != values[k]) VALID = 0;
        dst[idx] = values[k];
    }
    return HF_OK;
}

int hf_set_time(HFInstance* in, double t) {
    if (!isfinite(t)) {
        log_error(in, "time %g is not finite", t);
        return HF_ERROR;
    }
    if (t != T) VALID = 0;
    T = t;
    return HF_OK;
}

void hf_set_start_time(HFInstance* in, double t) {
    hf_set_time(in, t);
    in->dyn[HF_D_T0] = t;
    in->dyn[HF_D_TICKS] = 0;
    in->cs_restart = 1;
}

int hf_set_states(HFInstance* in, const double* x, size_t n) {
    if (n != (size_t)NX) {
        log_error(in, "expected %d continuous states but got %zu", NX, n);
        return HF_ERROR;
    }
    for (int i = 0; i < NX; i++)
        if (!isfinite(x[i])) {
            log_error(in, "state %s (value reference %d): value %g is not finite", in->m->names[1 + i], 1 + i, x[i]);
            return HF_ERROR;
        }
    if (memcmp(in->x, x, NX * sizeof(double))) VALID = 0;
    memcpy(in->x, x, NX * sizeof(double));
    return HF_OK;
}

/* ---------------------------------------------------------------- directional derivatives */

static int eval_fwd(HFInstance* in) {
    double t = T;
    int n = NX + NZ;
    in->arg[0] = &t; in->arg[1] = in->x; in->arg[2] = in->z; in->arg[3] = in->u; in->arg[4] = in->p;
    in->arg[5] = in->seed; in->arg[6] = in->seed + NX; in->arg[7] = in->seed + n; in->arg[8] = in->seed + n + NU;
    in->res[0] = in->sens; in->res[1] = in->sens + NX; in->res[2] = in->sens + n;
    return !in->m->fn[HF_FWD](in->arg, in->res, in->iw, in->w, 0);
}

/* total derivative along the DAE: dz = -(d alg/dz)^-1 (d alg/d(x,u,p)) * seed */
int hf_directional(HFInstance* in, const unsigned* unknowns, size_t nun, const unsigned* knowns, size_t nk,
                   const double* seed, double* sens) {
    const HFModel* m = in->m;
    int idx, n = NX + NZ;
    for (size_t k = 0; k < nk; k++)
        if (!(hf_class(m, knowns[k], &idx) & (HF_X | HF_U | HF_P))) {
            log_error(in, "directional derivative: value reference %u (%s) is not a known (state, input or parameter)",
                      knowns[k], hf_class(m, knowns[k], &idx) ? m->names[knowns[k]] : "invalid");
            return HF_ERROR;
        }
    for (size_t k = 0; k < nun; k++)
        if (!(hf_class(m, unknowns[k], &idx) & (HF_DX | HF_Z | HF_Y))) {
            log_error(in, "directional derivative: value reference %u (%s) is not an unknown (derivative, algebraic "
                      "variable or output)", unknowns[k], hf_class(m, unknowns[k], &idx) ? m->names[unknowns[k]] : "invalid");
            return HF_ERROR;
        }
    if (hf_update(in) != HF_OK) return HF_ERROR;
    memset(in->seed, 0, (n + NU + NP) * sizeof(double));
    for (size_t k = 0; k < nk; k++) {
        int cls = hf_class(m, knowns[k], &idx);
        in->seed[idx + (cls == HF_X ? 0 : cls == HF_U ? n : n + NU)] += seed[k];
    }
    if (!eval_fwd(in)) goto fail;
    if (NZ > 0) {
        if (!factor_gz(in)) return HF_ERROR;
        for (int i = 0; i < NZ; i++) in->seed[NX + i] = -in->sens[NX + i];
        lu_solve(NZ, in->lz, in->pz, in->rz, in->nom + NX, in->seed + NX);
        if (!eval_fwd(in)) goto fail;
    }
    for (size_t k = 0; k < nun; k++) {
        int cls = hf_class(m, unknowns[k], &idx);
        sens[k] = cls == HF_DX ? in->sens[idx] : cls == HF_Z ? in->seed[NX + idx] : in->sens[n + idx];
    }
    return HF_OK;
fail:
    log_error(in, "directional derivative: evaluation failed at t = %g", T);
    return HF_ERROR;
}

int hf_dependencies(HFInstance* in, unsigned vr, int initial, const int** idx, size_t* n) {
    int i, cls = hf_class(in->m, vr, &i);
    if (!(cls & (HF_DX | HF_Y | (initial ? HF_X : 0)))) {
        log_error(in, "dependencies: value reference %u (%s) is not an output or a state derivative", vr,
                  cls ? in->m->names[vr] : "invalid");
        return HF_ERROR;
    }
    const int* ptr = initial ? in->m->ini_ptr : in->m->dep_ptr;
    *idx = (initial ? in->m->ini_idx : in->m->dep_idx) + ptr[vr];
    *n = (size_t)(ptr[vr + 1] - ptr[vr]);
    return HF_OK;
}

/* ---------------------------------------------------------------- sampled part */

/* the tolerance of "now is t_k": samples are never closer than Ts, times are sums of steps */
static double tick_tol(const HFInstance* in) { return 1e-9 * fmax(1.0, fabs(in->dyn[HF_D_T])); }

double hf_next_tick(const HFInstance* in) {
    if (!(in->m->Ts > 0)) return INFINITY;
    return in->dyn[HF_D_T0] + in->dyn[HF_D_TICKS] * in->m->Ts;
}

int hf_tick_due(const HFInstance* in) { return hf_next_tick(in) <= in->dyn[HF_D_T] + tick_tol(in); }

/* evaluate the sample at the current time: xd of the next sample into xdn, yd and sd */
static int eval_tick(HFInstance* in) {
    double t = T;
    in->arg[0] = &t; in->arg[1] = in->xd; in->arg[2] = in->u; in->arg[3] = in->p;
    in->res[0] = in->xdn; in->res[1] = in->yd; in->res[2] = in->sd;
    if (in->m->fn[HF_TICK](in->arg, in->res, in->iw, in->w, 0) || !all_finite(in->xdn, ND) || !all_finite(in->yd, NQ)
        || !all_finite(in->sd, NSG)) {
        log_error(in, "the sampled part evaluates to NaN or Inf at t = %g", T);
        return HF_ERROR;
    }
    return HF_OK;
}

static int preview(HFInstance* in) { return in->m->Ts > 0 ? eval_tick(in) : HF_OK; }

int hf_tick(HFInstance* in) {
    if (!hf_tick_due(in)) return HF_OK;
    if (eval_tick(in) != HF_OK) return HF_ERROR;
    memcpy(in->xd, in->xdn, ND * sizeof(double));
    in->dyn[HF_D_TICKS] += 1;
    hf_log(in, HF_OK, "logEvents", "sample %.0f at t = %.17g", in->dyn[HF_D_TICKS] - 1, T);
    return HF_OK;
}

/* ---------------------------------------------------------------- embedded solver (Co-Simulation)
 * SDIRK4 of Hairer & Wanner (Solving ODEs II, Table IV.6.5): 5 stages, gamma = 1/4, L-stable and
 * stiffly accurate (order 4, embedded order 3), applied to the index-1 DAE directly: every stage
 * solves X_i = x_n + h sum_j a_ij K_j with K_i = ode(X_i, Z_i), 0 = alg(X_i, Z_i) by simplified
 * Newton with the analytic Jacobian at (t_n, x_n, z_n). The local error estimate is filtered by
 * (I - h gamma J)^-1 (Shampine) so that stiff components do not force tiny steps. Tolerances:
 * rtol = the FMU tolerance, atol_i = rtol * nominal_i. */

#define NS 5
static const double GAM = 0.25;
static const double SA[NS][NS] = {
    {0.25, 0, 0, 0, 0},
    {0.5, 0.25, 0, 0, 0},
    {17.0 / 50, -1.0 / 25, 0.25, 0, 0},
    {371.0 / 1360, -137.0 / 2720, 15.0 / 544, 0.25, 0},
    {25.0 / 24, -49.0 / 48, 125.0 / 16, -85.0 / 12, 0.25}};
static const double SC[NS] = {0.25, 0.75, 11.0 / 20, 0.5, 1.0};
static const double SE[NS] = {-3.0 / 16, -27.0 / 32, 25.0 / 32, 0, 0.25};  /* b - b_hat */

/* weighted RMS norm of v with scale rtol * (nominal + max(|a|, |b|)) */
static double wrms(const double* v, const double* a, const double* b, const double* nom, int n, double rtol) {
    double s = 0;
    for (int i = 0; i < n; i++) {
        double sc = rtol * (nom[i] + fmax(fabs(a[i]), fabs(b[i])));
        s += (v[i] / sc) * (v[i] / sc);
    }
    return n ? sqrt(s / n) : 0;
}

/* one SDIRK step of size h from (t, x, z) with the Newton matrix factored in in->lu; the stage
 * unknowns end in in->X0 = [x_n+1; z_n+1]. Returns 0, the error norm and the slowest contraction
 * rate of the stage Newton iterations (0 if every stage converged in one iteration), or -1 if a
 * stage Newton iteration failed. */
static int sdirk_step(HFInstance* in, double t, double h, double* errn, double* theta_max, int* newton, double* eta_io) {
    const int n = NX + NZ;
    const double rtol = in->dyn[HF_D_TOL];
    double *X = in->X0, *Z = in->X0 + NX, *nom = in->nom, hg = h * GAM, eta = *eta_io;
    memcpy(Z, in->z, NZ * sizeof(double));
    for (int s = 0; s < NS; s++) {
        double* Ks = in->K + s * NX;
        for (int i = 0; i < NX; i++) {
            double acc = 0;
            for (int j = 0; j < s; j++) acc += SA[s][j] * in->K[j * NX + i];
            in->base[i] = in->x[i] + h * acc;
            X[i] = in->base[i] + hg * (s == 0 ? in->dx[i] : in->K[(s - 1) * NX + i]);
        }
        double dn_prev = 0;
        int converged = 0;
        for (int k = 0; k < NEWTON_STAGE_MAX && !converged; k++) {
            ++*newton;
            if (!eval_dae(in, t + SC[s] * h, X, Z, in->f, in->g, NULL)) return -1;
            for (int i = 0; i < NX; i++) in->sol[i] = -(X[i] - in->base[i] - hg * in->f[i]);
            for (int i = 0; i < NZ; i++) in->sol[NX + i] = -in->g[i];
            lu_solve_sparse(n, in->lu, in->piv, in->rs, in->nom, in->lsp, in->lsp + 2 * n + 2, in->sol);
            for (int i = 0; i < n; i++) X[i] += in->sol[i];
            double dn = wrms(in->sol, X, X, nom, n, rtol);
            if (k > 0) {
                double theta = dn / dn_prev;
                if (theta >= 0.99) return -1;
                if (theta > *theta_max) *theta_max = theta;
                eta = theta / (1 - theta);
            } else {
                eta = pow(fmax(eta, DBL_EPSILON), 0.8);
            }
            converged = eta * dn <= KAPPA || dn == 0;
            dn_prev = dn;
        }
        if (!converged) return -1;
        *eta_io = eta;
        for (int i = 0; i < NX; i++) Ks[i] = (X[i] - in->base[i]) / hg;
    }
    for (int i = 0; i < NX; i++) {
        double e = 0;
        for (int s = 0; s < NS; s++) e += SE[s] * in->K[s * NX + i];
        in->err[i] = h * e;
    }
    memset(in->err + NX, 0, NZ * sizeof(double));
    lu_solve_sparse(n, in->lu, in->piv, in->rs, in->nom, in->lsp, in->lsp + 2 * n + 2, in->err);
    *errn = wrms(in->err, in->x, X, nom, NX, rtol);
    return isfinite(*errn) ? 0 : -1;
}

/* Newton matrix [I - h gamma d(ode)/dx, -h gamma d(ode)/dz; d(alg)/dx, d(alg)/dz] into in->lu */
static int factor_newton(HFInstance* in, double h) {
    const int n = NX + NZ;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            double a = in->jac[i + j * n];
            in->lu[i + j * n] = i < NX ? (i == j) - h * GAM * a : a;
        }
    if (lu_factor(n, in->lu, in->piv, in->rs, in->nom)) return 0;
    lu_pattern(n, in->lu, in->lsp, in->lsp + 2 * n + 2);
    return 1;
}

/* Jacobian and factor reuse (the strategy of Hairer & Wanner's RADAU5): the Jacobian is evaluated
 * at the start of each doStep (so that a doStep depends on the FMU state alone and a rolled-back
 * step repeats exactly), then again only after a step whose Newton iterations contracted slower
 * than JAC_THETA, or when a Newton iteration with an older Jacobian fails. The Newton matrix is
 * factored again only when h changes; h is held when the error control would raise it by less
 * than HOLD_MAX. On the eliminated loaders the Jacobian costs about seven residuals and the dense
 * LU of [x; z] about as much again, so evaluating both at every step was most of the work. */
#ifndef HF_JAC_THETA
#define HF_JAC_THETA 0.1
#endif
#ifndef HF_HOLD_MAX
#define HF_HOLD_MAX 1.2
#endif

static int integrate(HFInstance* in, double t_comm, double H, double* last_time) {
    if (in->m->cs_integrate) return in->m->cs_integrate(in, t_comm, H, last_time);
    const double t_end = t_comm + H, rtol = in->dyn[HF_D_TOL];
    const double* nom = in->m->nominal + 1;
    int steps = 0, rejected = 0, jacs = 0, factors = 0, newton = 0;
    int jac_here = 0;     /* in->jac is the Jacobian at the current point */
    int jac_wanted = 1;   /* evaluate it before the next step */
    double h_lu = 0;      /* the step size of the Newton matrix factored in in->lu (0: none) */
    double eta = 1;       /* the Newton error factor of the last stage, carried to the next step's first stage while
                           * the factors stay (Hairer & Wanner's FACCON); 1 with new factors */
    T = t_comm;
    *last_time = T;
    if (hf_update(in) != HF_OK) return HF_ERROR;
    double h = in->dyn[HF_D_H];
    if (!(h > 0)) {  /* first step: h = 0.01 |x| / |der(x)| in the weighted norm */
        double d0 = wrms(in->x, in->x, in->x, nom, NX, rtol), d1 = wrms(in->dx, in->x, in->x, nom, NX, rtol);
        h = d1 > 0 ? 0.01 * d0 / d1 : H;
        h = fmin(fmax(h, 1e-10), H);
    }
    while (T < t_end) {
        /* the rest of the communication step in equal steps of at most the proposal h_wanted (so that
         * the factors last to its end, instead of one short step at the end of each) */
        const double hmin = 1e-14 * fmax(1, fabs(T)), h_wanted = h, rest = t_end - T;
        const double parts = rest <= 1.1 * h ? 1 : ceil(rest / h - 1e-9);
        int clipped = parts == 1;
        h = clipped ? rest : rest / parts;
        if (++steps > MAX_STEPS) {
            hf_log(in, HF_DISCARD, "logStatusDiscard", "doStep: more than %d internal steps at t = %g", MAX_STEPS, T);
            return HF_DISCARD;
        }
        if (jac_wanted) {
            if (!eval_jac(in, T, in->x, in->z)) {
                hf_log(in, HF_DISCARD, "logStatusDiscard", "doStep: non-finite Jacobian at t = %g", T);
                return HF_DISCARD;
            }
            jac_here = 1;
            jac_wanted = 0;
            h_lu = 0;
            jacs++;
        }
        double errn = INFINITY, theta = 0;
        int ok = 1;
        if (!(fabs(h - h_lu) <= 1e-9 * h)) {           /* a new h (not the rounding of rest / parts) */
            ok = factor_newton(in, h);
            h_lu = ok ? h : 0;
            eta = 1;
            factors++;
        }
        ok = ok && sdirk_step(in, T, h, &errn, &theta, &newton, &eta) == 0;
        /* a step must not end where the model is not finite */
        ok = ok && eval_dae(in, clipped ? t_end : T + h, in->X0, in->X0 + NX, in->f, in->g, NULL);
        if (ok && errn <= 1) {
            T = clipped ? t_end : T + h;
            memcpy(in->x, in->X0, NX * sizeof(double));
            memcpy(in->z, in->X0 + NX, NZ * sizeof(double));
            VALID = 0;
            jac_here = 0;
            jac_wanted = theta > HF_JAC_THETA;
            double fac = errn > 0 ? fmin(5, fmax(0.2, 0.9 * pow(errn, -0.25))) : 5;
            if (fac < 1)
                h *= fac;
            else                                           /* held below HOLD_MAX: the same steps, factors */
                h = fac <= HF_HOLD_MAX ? h_wanted : fmax(h * fac, h_wanted);
            if (hf_update(in) != HF_OK) return HF_ERROR;  /* z polished, der(x) at the new point */
            *last_time = T;
        } else {
            rejected++;
            if (!ok && !jac_here)
                jac_wanted = 1;                            /* retry h with the Jacobian of here */
            else
                h *= ok ? fmax(0.2, 0.9 * pow(errn, -0.25)) : 0.25;
        }
        if (h < hmin) {
            hf_log(in, HF_DISCARD, "logStatusDiscard", "doStep: step size %g below the minimum at t = %g (%s)", h, T,
                   ok ? "error test failed" : "Newton iteration failed");
            return HF_DISCARD;
        }
    }
    in->dyn[HF_D_H] = h;
    hf_log(in, HF_OK, "logEvents", "doStep to t = %g: %d internal steps, %d rejected, %d Jacobians, %d factorizations, "
           "%d Newton iterations", T, steps, rejected, jacs, factors, newton);
    return HF_OK;
}

/* the continuous part from the current time to t (nothing to integrate without states) */
static int advance(HFInstance* in, double t, double* last_time) {
    if (NX + NZ > 0) return integrate(in, T, t - T, last_time);
    if (t != T) VALID = 0;
    T = t;
    *last_time = T;
    return HF_OK;
}

int hf_do_step(HFInstance* in, double t_comm, double H, double* last_time) {
    if (!(in->m->Ts > 0)) return integrate(in, t_comm, H, last_time);
    const double t_end = t_comm + H;
    T = t_comm;
    *last_time = T;
    for (;;) {
        if (hf_tick(in) != HF_OK) return HF_ERROR;      /* the sample due now, with the inputs of now */
        double next = hf_next_tick(in);
        if (next >= t_end - tick_tol(in)) break;        /* a sample at t_end is the next step's */
        int status = advance(in, next, last_time);
        if (status != HF_OK) return status;
        T = next;                                       /* exactly on the sample grid */
    }
    return advance(in, t_end, last_time);
}

/* ---------------------------------------------------------------- FMU state */

typedef struct {
    const HFModel* model;
    size_t n;
    double dyn[];
} HFState;

static const char MAGIC[8] = "HFSTATE1";

static uint64_t token_hash(const char* s) {
    uint64_t h = 1469598103934665603ULL;  /* FNV-1a */
    while (*s) h = (h ^ (unsigned char)*s++) * 1099511628211ULL;
    return h;
}

int hf_state_check(HFInstance* in, const void* state, const char* function) {
    const HFState* s = state;
    if (!reg_has(s, OBJ_STATE)) {
        log_error(in, "%s: %p is not a live FMU state (freed already, or never returned by this FMU)", function,
                  state);
        return HF_ERROR;
    }
    if (s->model != in->m || s->n != in->ndyn) {
        log_error(in, "%s: the state was not created by this FMU", function);
        return HF_ERROR;
    }
    return HF_OK;
}

void* hf_state_get(HFInstance* in, void* previous) {
    if (previous && hf_state_check(in, previous, "getFMUState") != HF_OK) return NULL;
    HFState* s = previous ? previous : malloc(sizeof(HFState) + in->ndyn * sizeof(double));
    if (!s || (!previous && !reg_add(s, OBJ_STATE))) {
        if (!previous) free(s);
        log_error(in, "getFMUState: out of memory");
        return NULL;
    }
    s->model = in->m;
    s->n = in->ndyn;
    memcpy(s->dyn, in->dyn, in->ndyn * sizeof(double));
    in->cs_restart = 1;  /* the doStep after a snapshot depends on it alone, so that a rollback repeats it */
    return s;
}

int hf_state_set(HFInstance* in, const void* state) {
    if (hf_state_check(in, state, "setFMUState") != HF_OK) return HF_ERROR;
    const HFState* s = state;
    memcpy(in->dyn, s->dyn, in->ndyn * sizeof(double));
    in->cs_restart = 1;
    return HF_OK;
}

int hf_state_free(HFInstance* in, void* state) {
    if (!state) return HF_OK;  /* freeing NULL does nothing, as free() */
    if (hf_state_check(in, state, "freeFMUState") != HF_OK) return HF_ERROR;
    reg_remove(state, OBJ_STATE);
    free(state);
    return HF_OK;
}

size_t hf_state_size(const HFInstance* in) { return 16 + in->ndyn * sizeof(double); }

int hf_state_serialize(HFInstance* in, const void* state, unsigned char* bytes, size_t size) {
    if (hf_state_check(in, state, "serializeFMUState") != HF_OK) return HF_ERROR;
    const HFState* s = state;
    if (size < hf_state_size(in)) {
        log_error(in, "serializeFMUState: buffer of %zu bytes (need %zu)", size, hf_state_size(in));
        return HF_ERROR;
    }
    uint64_t h = token_hash(in->m->token);
    memcpy(bytes, MAGIC, 8);
    memcpy(bytes + 8, &h, 8);
    memcpy(bytes + 16, s->dyn, in->ndyn * sizeof(double));
    return HF_OK;
}

/* why the dynamic part d of a serialized state cannot be this FMU's state, or NULL if it can:
 * a mode of the FMI state machine, finite times, a tolerance in (0, 1), flags 0 or 1, a whole
 * number of samples, finite values and inputs and parameters within their bounds (what hf_set
 * guarantees of a state that getFMUState copied) */
static const char* state_problem(const HFInstance* in, const double* d, char* buf, size_t len) {
    const HFModel* m = in->m;
    double mode = d[HF_D_MODE];
    int imode = mode >= 1 && mode <= 1 << 30 && mode == floor(mode) ? (int)mode : 0;
    if (!imode || (imode & (imode - 1)) || (imode & ~in->modes))
        snprintf(buf, len, "mode %g is not a state of the FMI state machine", mode);
    else if (!isfinite(d[HF_D_T]) || !isfinite(d[HF_D_T0]) || !isfinite(d[HF_D_H]) || d[HF_D_H] < 0)
        snprintf(buf, len, "time %g, start time %g or step size %g is not finite", d[HF_D_T], d[HF_D_T0], d[HF_D_H]);
    else if (!(d[HF_D_TOL] > 0 && d[HF_D_TOL] < 1))
        snprintf(buf, len, "tolerance %g is not in (0, 1)", d[HF_D_TOL]);
    else if ((d[HF_D_STOPDEF] != 0 && d[HF_D_STOPDEF] != 1) || isnan(d[HF_D_STOP]) ||
             (d[HF_D_STOPDEF] == 1 && !isfinite(d[HF_D_STOP])))
        snprintf(buf, len, "stop time %g (defined: %g) is invalid", d[HF_D_STOP], d[HF_D_STOPDEF]);
    else if ((d[HF_D_VALID] != 0 && d[HF_D_VALID] != 1) || !(d[HF_D_TICKS] >= 0 && d[HF_D_TICKS] <= 1e15 &&
             d[HF_D_TICKS] == floor(d[HF_D_TICKS])) || !isfinite(d[HF_D_HEADER - 1]))
        snprintf(buf, len, "flags (valid %g, samples taken %g) are invalid", d[HF_D_VALID], d[HF_D_TICKS]);
    else {
        for (size_t k = HF_D_HEADER; k < in->ndyn; k++)
            if (!isfinite(d[k])) {
                snprintf(buf, len, "value %zu of the state is %g", k - HF_D_HEADER, d[k]);
                return buf;
            }
        const double* u = d + HF_D_HEADER + m->nx + m->nz;  /* u, p contiguous, as in dyn */
        unsigned first = 1 + 2 * m->nx + m->nz;
        for (int k = 0; k < m->nu + m->np; k++)
            if (u[k] < m->min[first + k] || u[k] > m->max[first + k]) {
                snprintf(buf, len, "%s = %g is outside its bounds [%g, %g]", m->names[first + k], u[k],
                         m->min[first + k], m->max[first + k]);
                return buf;
            }
        return NULL;
    }
    return buf;
}

void* hf_state_deserialize(HFInstance* in, const unsigned char* bytes, size_t size) {
    uint64_t h = token_hash(in->m->token);
    if (!bytes || size != hf_state_size(in) || memcmp(bytes, MAGIC, 8) || memcmp(bytes + 8, &h, 8)) {
        log_error(in, "deserializeFMUState: %zu bytes are not a serialized state of this FMU (%zu expected)%s", size,
                  hf_state_size(in), !bytes || size < 16 ? "" : memcmp(bytes, MAGIC, 8) ? ": wrong magic word"
                  : memcmp(bytes + 8, &h, 8) ? ": made by another FMU" : "");
        return NULL;
    }
    HFState* s = malloc(sizeof(HFState) + in->ndyn * sizeof(double));
    if (!s || !reg_add(s, OBJ_STATE)) {
        free(s);
        log_error(in, "deserializeFMUState: out of memory");
        return NULL;
    }
    s->model = in->m;
    s->n = in->ndyn;
    memcpy(s->dyn, bytes + 16, in->ndyn * sizeof(double));  /* memcpy: bytes need not be aligned */
    char why[256];
    if (state_problem(in, s->dyn, why, sizeof(why))) {
        log_error(in, "deserializeFMUState: the serialized state is corrupt: %s", why);
        reg_remove(s, OBJ_STATE);
        free(s);
        return NULL;
    }
    return s;
}
