/* hydroflex FMU core: the FMI-version independent part of an exported model.
 *
 * The generated model.c describes one semi-explicit index-1 DAE
 *     der(x) = ode(t, x, z, u, p),   0 = alg(t, x, z, u, p),   y = out(t, x, z, u, p)
 * and optionally a sampled (discrete-time) part, updated at the sample instants
 * t_k = t_start + k*Ts (time events):
 *     (xd, yd, sd) <- sample(t_k, xd, u(t_k), p)
 * xd: discrete states, yd: discrete outputs (held until the next sample: a zero-order hold),
 * sd: recorded internal signals; through an HFModel table and four CasADi-generated functions
 * (dae, jac, fwd, sample). fmi2Functions.c / fmi3Functions.c map the FMI calls onto this API.
 *
 * Value references (identical in FMI 2.0 and 3.0), blocks in this order:
 *   0 time | x (nx) | der(x) (nx) | z (nz) | u (nu) | p (np) | y (ny) | xd (nd) | yd (nq) | sd (ns)
 *
 * Everything of a model instance lives in its HFInstance; the one process-wide structure is the
 * registry of live instances and FMU states (hf_live), so that a call on a freed or foreign
 * pointer is refused instead of crashing the importer.
 * SPDX-License-Identifier: MIT
 */
#ifndef HF_CORE_H
#define HF_CORE_H

#include <stddef.h>

typedef long long int hf_int;  /* casadi_int of the generated code */
typedef int (*hf_fn)(const double** arg, double** res, hf_int* iw, double* w, int mem);
typedef int (*hf_work_fn)(hf_int* sz_arg, hf_int* sz_res, hf_int* sz_iw, hf_int* sz_w);

/* CasADi functions:  dae: (t,x,z,u,p) -> (ode, alg, out)
 *                    jac: (t,x,z,u,p) -> the nonzeros of d[ode;alg]/d[x;z], column-major
 *                         in the pattern jac_colind / jac_row (compressed columns)
 *                    fwd: (t,x,z,u,p,dx,dz,du,dp) -> (dode, dalg, dout)
                   sample: (t,xd,u,p) -> (xd at the next sample, yd, sd)
 *                   init: (t,x,z,u,p,x_entry) -> the residual of the initialization (n_init rows)
 *               init_jac: (t,x,z,u,p,x_entry) -> its nonzeros d/d[x;z] in init_colind / init_row
 *                  jac_z: (t,x,z,u,p) -> the nonzeros of d(alg)/dz alone, in jacz_colind / jacz_row
 *                         (the Newton solve of z and the directional derivatives need only this
 *                         block, a small part of jac on an eliminated model)
 *                    alg: (t,x,z,u,p) -> alg alone (the residual of that Newton solve) */
enum { HF_DAE, HF_JAC, HF_FWD, HF_TICK, HF_INIT, HF_INIT_JAC, HF_JAC_Z, HF_ALG, HF_NFUN };

/* status codes: the values of fmi2Status and fmi3Status */
enum { HF_OK = 0, HF_WARNING = 1, HF_DISCARD = 2, HF_ERROR = 3, HF_FATAL = 4 };

/* variable classes, used as masks for what may be set in an FMI state */
enum { HF_TIME = 1, HF_X = 2, HF_DX = 4, HF_Z = 8, HF_U = 16, HF_P = 32, HF_Y = 64, HF_XD = 128, HF_YD = 256,
       HF_SD = 512 };

typedef enum { HF_ME = 0, HF_CS = 1 } HFKind;

struct HFInstance;

typedef struct {
    const char *identifier, *token;
    int nx, nz, nu, np, ny;
    int nd, nq, ns;            /* sampled part: discrete states, discrete outputs, signals */
    double Ts;                 /* sample time [s]; 0: no sampled part */
    const char *const *names;  /* per value reference */
    const double *start, *min, *max, *nominal;  /* per value reference; min/max +-INFINITY if unbounded */
    double tolerance;          /* DefaultExperiment tolerance (relative) */
    int has_me, has_cs;
    hf_fn fn[HF_NFUN];
    hf_work_fn work[HF_NFUN];
    /* dependencies per value reference, CSR: knowns of vr are dep_idx[dep_ptr[vr] .. dep_ptr[vr+1]-1];
     * run-time (Outputs / Derivatives) and initialization (InitialUnknowns) tables */
    const int *dep_ptr, *dep_idx, *ini_ptr, *ini_idx;
    /* sparsity of the Jacobian (CCS): the nonzeros of column j are jac_colind[j] ..
     * jac_colind[j+1]-1, in the rows jac_row[...] */
    int jac_nnz;
    const int *jac_colind, *jac_row;
    /* the initialization solved when initialization mode ends (hf_initialize): n_init residual rows
     * in the unknowns [x; z] (0: the start values are the initial point), their labels for the
     * messages and the sparsity of their Jacobian (CCS, as jac) */
    int n_init;
    const char* init_mode;
    const char* const* init_labels;
    int init_nnz;
    const int *init_colind, *init_row;
    /* sparsity of d(alg)/dz (CCS, nz x nz) */
    int jacz_nnz;
    const int *jacz_colind, *jacz_row;
    /* the Co-Simulation solver: "sdirk4" (hf_core.c, cs_integrate NULL) or "bdf" (hf_bdf.c on
     * SUNDIALS IDAS: cs_integrate = hf_bdf_integrate, cs_free = hf_bdf_free; cs_dcj: IDA's c_j
     * change at which it builds a new Jacobian, 0 for SUNDIALS's default) */
    const char* cs_solver;
    int (*cs_integrate)(struct HFInstance* inst, double t_comm, double h, double* last_time);
    void (*cs_free)(struct HFInstance* inst);
    double cs_dcj;
} HFModel;

typedef struct HFInstance HFInstance;
typedef void (*hf_log_fn)(HFInstance* inst, int status, const char* category, const char* message);

/* dynamic part (what an FMU state snapshot copies):
 * [mode, t, tol, h_next, stop_time, stop_defined, valid, ticks, t_start, spare | x | z | u | p | dx | y | xd | yd | sd]
 * ticks: the samples taken so far (the next one is at t_start + ticks*Ts) */
enum { HF_D_MODE, HF_D_T, HF_D_TOL, HF_D_H, HF_D_STOP, HF_D_STOPDEF, HF_D_VALID, HF_D_TICKS, HF_D_T0,
       HF_D_HEADER = 10 };

struct HFInstance {
    const HFModel* m;
    char* name;
    HFKind kind;
    int logging;
    hf_log_fn log;
    void* env;        /* FMI layer data (callbacks, instance environment) */
    size_t ndyn;
    double* dyn;
    double *x, *z, *u, *p, *dx, *y, *xd, *yd, *sd;  /* views into dyn */
    double* xdn;      /* discrete states of the next sample (work) */
    /* work memory */
    const double** arg;
    double** res;
    hf_int* iw;
    double* w;
    double *f, *g, *jac, *jnz, *lu, *seed, *sens, *sol;  /* jac dense, jnz its nonzeros */
    int* piv;
    double *K, *X0, *base, *err, *nom;  /* embedded solver; nom: nominals of [x; z] */
    double* rs;       /* row scales of the factored matrix in lu (equilibration) */
    double *lz, *rz;  /* LU factors of d(alg)/dz and their row scales (apart from lu, which keeps the
                       * Co-Simulation solver's Newton matrix across its steps) */
    int* pz;
    int* lsp;         /* the nonzero pattern of the factors in lu (lu_pattern: pointers, then indices) */
    double* ini;      /* work of hf_initialize (allocated only if the model has an initialization) */
    void* cs;         /* the Co-Simulation solver's memory (IDAS for cs_solver "bdf"; NULL for SDIRK4) */
    int cs_restart;   /* the next doStep starts the solver afresh (reset, initialization, FMU state) */
    int modes;        /* the FMI layer's legal values of dyn[HF_D_MODE] (bit mask), for state checks */
    char msg[1024];
};

/* the model table, defined in the generated model.c */
extern const HFModel hf_model;

HFInstance* hf_new(const HFModel* m, const char* name, HFKind kind, int logging, hf_log_fn log, void* env);
void hf_free(HFInstance* inst);
/* is inst an instance returned by hf_new and not yet freed? Looks the pointer up in the registry
 * without dereferencing it: a freed, foreign or garbage pointer gives 0 */
int hf_live(const void* inst);
void hf_reset(HFInstance* inst);  /* back to start values, time 0 */
void hf_log(HFInstance* inst, int status, const char* category, const char* fmt, ...);

int hf_class(const HFModel* m, unsigned vr, int* index);  /* class of a value reference, 0 if invalid */
int hf_update(HFInstance* inst);  /* solve z, evaluate der(x) and y if not valid */
/* solve the model's initialization (HFModel.n_init rows) for the current parameters and inputs at
 * the current time, from the current x, z (a damped Gauss-Newton / Levenberg-Marquardt iteration
 * in scaled variables); called when initialization mode ends */
int hf_initialize(HFInstance* inst);
int hf_get(HFInstance* inst, const unsigned* vr, size_t n, double* values);
int hf_set(HFInstance* inst, const unsigned* vr, size_t n, const double* values, int settable, const char* where);
int hf_set_time(HFInstance* inst, double t);
void hf_set_start_time(HFInstance* inst, double t);  /* setupExperiment / enterInitializationMode */
int hf_set_states(HFInstance* inst, const double* x, size_t n);
int hf_directional(HFInstance* inst, const unsigned* unknowns, size_t nu, const unsigned* knowns, size_t nk,
                   const double* seed, double* sens);
int hf_dependencies(HFInstance* inst, unsigned vr, int initial, const int** idx, size_t* n);

/* Co-Simulation: integrate from the current time over h (the embedded SDIRK4 of hf_core.c, or
 * SUNDIALS IDAS, hf_bdf.c, where the model table's cs_integrate is set), taking the
 * samples t_k in [t_comm, t_comm + h) on the way (one at t_comm + h is left to the next step,
 * which starts with the inputs of that instant).
 * On failure the instance stays at *last_time, the last accepted internal step. */
int hf_do_step(HFInstance* inst, double t_comm, double h, double* last_time);

/* the IDAS Co-Simulation solver (hf_bdf.c, in the FMUs exported with cs_solver="bdf") */
int hf_bdf_integrate(HFInstance* inst, double t_comm, double h, double* last_time);
void hf_bdf_free(HFInstance* inst);

/* the sampled part: is a sample due at the current time, the time of the next sample (INFINITY
 * if there is no sampled part), and take the sample (tick) at the current time */
int hf_tick_due(const HFInstance* inst);
double hf_next_tick(const HFInstance* inst);
int hf_tick(HFInstance* inst);

/* FMU state snapshots: an opaque copy of dyn, serialized with a header. Every state is registered
 * while it lives: a freed or foreign state pointer is refused with an error (function: the FMI
 * function's name, for the message) */
void* hf_state_get(HFInstance* inst, void* previous);
int hf_state_set(HFInstance* inst, const void* state);
int hf_state_check(HFInstance* inst, const void* state, const char* function);
int hf_state_free(HFInstance* inst, void* state);
size_t hf_state_size(const HFInstance* inst);
int hf_state_serialize(HFInstance* inst, const void* state, unsigned char* bytes, size_t size);
void* hf_state_deserialize(HFInstance* inst, const unsigned char* bytes, size_t size);

#endif
